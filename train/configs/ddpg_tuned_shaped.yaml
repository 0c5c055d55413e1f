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
ddpg:
  env_id: EWIP-v0
  env_kwargs:
    control_dt: 0.05
    x_error_weight: 0.15          # changed from the env's 0.75 (the paper's): see above
    velocity_error_weight: 0.1    # changed from the env's 0.5 (the paper's): see above
  n_timesteps: 1000000
  normalize: {norm_obs: true, norm_reward: false}  # changed: the raw observations span mm errors to
                                  # ~20 rad wheel angles; per-feature scaling makes the error history visible
  learning_rate_actor: 1.0e-4     # changed from 1e-5: at 1e-5 the actor barely moves in the ~1e5
  learning_rate_critic: 1.0e-3    # updates an hour allows; both x10, ratio kept
  buffer_size: 1000000
  gamma: 0.99
  batch_size: 128                 # changed from 64: steadier critic targets per update
  tau: 0.005                      # changed from 1e-3: faster-tracking target networks (SB3 default)
  learning_starts: 5000           # changed: ~100 random-ish episodes before updates start
  train_freq: 1
  gradient_steps: 1
  noise_type: normal              # changed from OU 0.3: at 0.3 the robot falls within ~0.4 s and
  noise_std: 0.1                  # never sees the move / stop phases of the trajectory
  policy_kwargs:
    net_arch: [128, 128]          # changed from 400-300: ~4x cheaper per update (measured 4 ms vs
                                  # >10 ms CPU per update at 256-256), ample for a balancing task
  eval_freq: 5000
  checkpoint_freq: 25000
  stop_on_success: true           # the aim: the first policy that completes the trajectory
