# ddpg_tuned.yaml plus a reward change, for the variant WITHOUT error history.
# Why: the 10-state observation holds no time and no reference, so this policy can only be
# a fixed state feedback that drives to x = 2 m (it cannot know when the hold ends). With
# the env's weights (x error 0.75, velocity error 0.5) the tanh-saturated cost is flat far
# from the reference, and ddpg_tuned.yaml found no success in 210k steps / 37.6 min (its
# final x ranged from -3.7 m to past +4 m); PPO got stuck standing still at x = 0.
# Returns measured in the env for the LQR driven along stand-ins for such policies
# (0.01 s; default weights / these weights): stand at 0: 92 / 162; ramp 0->2 m over
# 0-10 s: 69 / 227; over 1.5-8.5 s: 132 / 247; the paper's trajectory: 238 / 268. With the
# tracking weights / 5 every way of getting to 2 m beats standing by >= 60 (vs -23..+40).
# Tried before, not kept: weights 0.05 (moving then gains only ~30; run ddpg_tuned_shaped005_s0).
# The rest as ddpg_tuned.yaml (see its comments for what it changes from the paper).
extends: ddpg_tuned.yaml
ddpg:
  env_kwargs:
    control_dt: 0.05
    x_error_weight: 0.15          # changed from the env's 0.75 (the paper's): see above
    velocity_error_weight: 0.1    # changed from the env's 0.5 (the paper's): see above
