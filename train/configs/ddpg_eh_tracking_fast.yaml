# The tracking protocol's DDPG-EH (ddpg_eh_tracking.yaml: its task, reward, domain randomization, network,
# budget and exploration) on the jitted learner: the algorithm lever of the tracking ablation
# (train/studies/tracking_ablation.yaml). Changed from ddpg_eh_tracking, and why: only learner: jax.
extends: ddpg_eh_tracking.yaml
ddpg:
  learner: jax
