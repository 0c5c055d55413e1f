# The paper protocol at the paper's budget (train/studies/paper_protocol_budget.yaml) without the error
# history: ppo_eh_tuned_fast.yaml (see there for what it changes from ppo_eh_tuned, and why) on EWIP-v0, the
# only change.
extends: ppo_eh_tuned_fast.yaml
ppo:
  env_id: EWIP-v0
