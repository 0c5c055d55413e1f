# TD3-EH in the paper protocol (beyond the paper: its "other RL algorithms"), the base of
# train/tunes/paper_tuned.yaml: ddpg_eh_tuned_fast.yaml with the algorithm td3 (policy delay 2, target
# smoothing 0.2: the jitted learner's defaults); everything else as that config.
td3:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.05
  backend: analytic
  n_envs: 16
  n_timesteps: 2000000
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate_actor: 1.0e-4
  learning_rate_critic: 1.0e-3
  buffer_size: 1000000
  gamma: 0.99
  batch_size: 256
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 4
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [128, 128]
  eval_freq: 50000
  checkpoint_freq: 200000
  stop_on_success: false
