# ppo_tuned.yaml plus a reward change, for the variant WITHOUT error history.
# Why: the 10-state observation holds no time and no reference, so this policy can only
# be a fixed state feedback that drives to x = 2 m. With the env's weights (x error 0.75,
# velocity error 0.5) the tanh-saturated cost is flat whenever the robot is far from the
# reference, so moving toward 2 m earns nothing until it is within ~0.4 m, while moving
# during the 3 s hold costs at once: ppo_tuned.yaml stood still at x = 0 for 1.0e6 steps
# (12 min). Dividing the two tracking weights by 5 keeps the cost in tanh's sloped range
# at errors up to ~2 m, so approaching the goal pays from the start.
# Everything else as ppo_tuned.yaml (see its comments).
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
  gamma: 0.99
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
