# ppo_tuned_shaped.yaml plus exploring starts, for PPO WITHOUT error history.
# Why: this policy sees no time and no reference, so it must become a state feedback that
# drives to x = 2 m. Every run from x = 0 (ppo_tuned: 2.9e6 steps / 45 min with the env's
# reward; ppo_tuned_shaped and its variants: 0.4-1.2e6 steps each) first learned to balance
# near x = 0 and then stood still there: the states near 2 m that would teach it where to
# go were never visited. Here each training episode starts at rest at x ~ U[-0.5, 2.5] m
# (the reference is unchanged, so a start at 2 m is "ahead" during the hold), which puts
# those states in the data from the first update.
# The reward as ppo_tuned_shaped.yaml (its comments say why); the rest as ppo_tuned.yaml.
ppo:
  env_id: EWIP-v0
  env_kwargs:
    control_dt: 0.01
    x_error_weight: 0.15          # changed from the env's 0.75 (the paper's): see above
    velocity_error_weight: 0.1    # changed from the env's 0.5 (the paper's): see above
    saturate_cost: false          # changed from the env's true: see above
  n_timesteps: 20000000
  start_x_range: [-0.5, 2.5]      # added: exploring starts, see above (evaluation still starts at x = 0)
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
