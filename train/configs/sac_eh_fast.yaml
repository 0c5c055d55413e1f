# SAC-EH in the paper protocol (beyond the paper: its "other RL algorithms"), the base of
# train/tunes/paper_tuned.yaml: ddpg_eh_tuned_fast.yaml's task, reward (the env's default), robots, budget
# (2e6 steps, the paper's DDPG budget) and network, with SAC's own exploration as
# sac_eh_tracking_fast.yaml (one learning rate 3e-4, ent_coef auto_0.1, log_std_init -2, no noise_type).
sac:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.05
  backend: analytic
  n_envs: 16
  n_timesteps: 2000000
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  ent_coef: auto_0.1
  buffer_size: 1000000
  gamma: 0.99
  batch_size: 256
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 4
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -2.0
  eval_freq: 50000
  checkpoint_freq: 200000
  stop_on_success: false
