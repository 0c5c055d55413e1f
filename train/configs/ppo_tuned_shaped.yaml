# ppo_tuned.yaml plus a reward change, for the variant WITHOUT error history.
# Why: the 10-state observation holds no time and no reference, so this policy can only be
# a fixed state feedback that drives to x = 2 m (it cannot know when the hold ends). The
# state "still at x = 0" is then seen both during the 3 s hold, where moving forward costs
# x_error_weight per metre and step, and, by a policy that stands, during the 7 s after it,
# where moving forward gains x_error_weight x the slope of the saturated cost,
# 1 - tanh^2(cost / 0.3). With the env's weights (0.75, 0.5) that slope is ~0 far from the
# reference, so standing is a local optimum: ppo_tuned.yaml stood still at x = 0 (no success
# in 2.9e6 steps, 44.7 min). With the weights / 5 (0.15, 0.1) the slope is still only ~0.4 at 2 m and
# 7 x 0.4 ~ 3 x 1: PPO moved at first, then went back to standing, with gamma 0.99 (run
# ppo_tuned_shaped015_s0) and with 0.999 (ppo_tuned_shaped015g999_s0); weights 0.05 gave
# too little to gain (ppo_tuned_shaped005_s0). So: weights / 5 and the unsaturated cost
# (the paper's literal 0.3 - cost), slope 1 everywhere. With weights this small the cost
# stays below ~0.35 per step even 2 m off, so falling never pays. Returns of the LQR driven
# along stand-ins for such policies (0.01 s, these settings): stand at 0: 125; ramp 0->2 m
# over 0-10 s: 225; over 1.5-8.5 s: 245; the paper's trajectory: 258.
# The rest as ppo_tuned.yaml (see its comments for what it changes from the paper).
extends: ppo_tuned.yaml
ppo:
  env_kwargs:
    control_dt: 0.01
    x_error_weight: 0.15          # changed from the env's 0.75 (the paper's): see above
    velocity_error_weight: 0.1    # changed from the env's 0.5 (the paper's): see above
    saturate_cost: false          # changed from the env's true: see above
