# The paper protocol at the paper's budget (train/studies/paper_protocol_budget.yaml) without the error
# history: ddpg_eh_tuned_fast.yaml (see there for what it changes, and why) on EWIP-v0, the only change.
extends: ddpg_eh_tuned_fast.yaml
ddpg:
  env_id: EWIP-v0
