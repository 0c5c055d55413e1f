# The tracking protocol's PPO-EH (ppo_eh_tracking_v2.yaml: its task, reward, domain randomization, network
# and budget) on the jitted learner, the base of the tracking ablation (train/studies/tracking_ablation.yaml).
# Changed from ppo_eh_tracking_v2, and why: only learner: jax (the JAX env of the same analytic model, its
# disturbances drawn from the same definitions; ~3x the SB3 path's env steps per second on one core), so that
# the ablation's budgets (x1, x4, x16 of 12 M steps) take minutes to hours rather than days.
extends: ppo_eh_tracking_v2.yaml
ppo:
  learner: jax
