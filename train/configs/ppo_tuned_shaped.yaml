# ppo_tuned.yaml plus a reward change and a longer discount, for the variant WITHOUT error history.
# Why: the 10-state observation holds no time and no reference, so this policy can only be
# a fixed state feedback that drives to x = 2 m (it cannot know when the hold ends). With
# the env's weights (x error 0.75, velocity error 0.5) the tanh-saturated cost is flat far
# from the reference: standing still is a strong local optimum
# (ppo_tuned.yaml stood still at x = 0 for 1.0e6 steps, 12 min).
# Returns measured in the env for the LQR driven along stand-ins for such policies
# (0.01 s; default weights / these weights): stand at 0: 92 / 162; ramp 0->2 m over
# 0-10 s: 69 / 227; over 1.5-8.5 s: 132 / 247; the paper's trajectory: 238 / 268. With the
# tracking weights / 5 every way of getting to 2 m beats standing by >= 60 (vs -23..+40).
# Tried before, not kept: these weights with gamma 0.99 (moved at first, then stood again;
# run ppo_tuned_shaped015_s0), and weights 0.05 (moving then gains only ~30: stood;
# run ppo_tuned_shaped005_s0).
# The rest as ppo_tuned.yaml (see its comments for what it changes from the paper).
ppo:
  env_id: EWIP-v0
  env_kwargs:
    control_dt: 0.01
    x_error_weight: 0.15          # changed from the env's 0.75 (the paper's): see above
    velocity_error_weight: 0.1    # changed from the env's 0.5 (the paper's): see above
  n_timesteps: 20000000
  n_envs: 8                       # changed from 1: more decorrelated data per update
  vec_env: dummy                  # in-process: on 2 shared cores worker processes only add IPC
  normalize: {norm_obs: true, norm_reward: true}  # changed: scale observations (mm errors vs ~20 rad
                                  # wheel angle) and returns (the -50 fall vs <= 0.3 per step)
  learning_rate: 3.0e-4           # changed from 1e-4: SB3's default, ~3x faster progress per update
  gamma: 0.999                    # changed from 0.99: at 100 Hz 0.99 sees ~1 s ahead, and the
                                  # gain of moving during the 3 s hold comes seconds later
  n_steps: 256                    # x 8 envs = 2048 steps per rollout
  batch_size: 256
  n_epochs: 10                    # changed from 3: more use of each (costly) rollout
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0                   # changed from 0.01: entropy bonus keeps the noise PPO is criticised for
  use_sde: true                   # changed: state-dependent exploration held for 4 steps (40 ms):
  sde_sample_freq: 4              # white noise at 100 Hz is filtered out by the plant, and jitters
  policy_kwargs:
    log_std_init: -1.0
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 20000
  checkpoint_freq: 200000
  stop_on_success: true           # the aim: the first policy that completes the trajectory
