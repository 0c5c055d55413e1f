# The paper's PPO settings (ppo.yaml) on the jitted learner, for the paper protocol at the paper's budget:
# ppo_eh_paper_fast.yaml (see there for what it changes from the paper's, and why) without the error history.
extends: ppo_eh_paper_fast.yaml
ppo:
  env_id: EWIP-v0
