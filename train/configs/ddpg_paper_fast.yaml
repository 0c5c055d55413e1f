# The paper's DDPG settings (ddpg.yaml) on the jitted learner, for the paper protocol at the paper's budget:
# ddpg_eh_paper_fast.yaml (see there for what it changes from the paper's, and why) without the error history.
extends: ddpg_eh_paper_fast.yaml
ddpg:
  env_id: EWIP-v0
