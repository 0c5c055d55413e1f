# ppo_tuned_starts.yaml with another TRAINING reference, for PPO WITHOUT error history.
# Why: a policy that sees no time and no reference can only settle at a fixed point, and
# with the per-step |x_ref - x| cost the best fixed point is the median of x_ref over the
# episode. On the paper's trajectory (0 m for 3 s, ramp for 4 s, 2 m for 3 s) that median
# is 1 m -- and that is exactly where ppo_tuned_starts settled (x = 1.0 m at 10 s, 1.2e6
# steps). Trained on a reference that leaves at once (0 -> 2 m over 0-4 s, then 2 m for
# 6 s) the median is 2 m, the goal. Evaluation (and the shipped policy's test) still run
# on the paper's trajectory; the price is that this policy cannot wait out the 3 s hold.
# The rest as ppo_tuned_starts.yaml (exploring starts), ppo_tuned_shaped.yaml (reward) and
# ppo_tuned.yaml (PPO settings), whose comments say why.
extends: ppo_tuned_starts.yaml
ppo:
  env_kwargs:
    control_dt: 0.01
    x_error_weight: 0.15          # changed from the env's 0.75 (the paper's): see ppo_tuned_shaped.yaml
    velocity_error_weight: 0.1    # changed from the env's 0.5 (the paper's): see ppo_tuned_shaped.yaml
    saturate_cost: false          # changed from the env's true: see ppo_tuned_shaped.yaml
    trajectory: [[0.0, 0.0, 0.1], [4.0, 2.0, 0.1], [10.0, 2.0, 0.1]]  # training reference: see above
