# ppo_eh_tuned.yaml without the error history (EWIP-v0): the same tuning of the paper's PPO to learn
# within ~1 h on a shared 2-core CPU (see there for what it keeps from the paper, what it changes, and why).
extends: ppo_eh_tuned.yaml
ppo:
  env_id: EWIP-v0
