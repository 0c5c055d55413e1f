# The tracking protocol's DDPG-EH (ddpg_eh_tracking.yaml: its task, reward, domain randomization, network,
# budget and exploration) on the jitted learner: the algorithm lever of the tracking ablation
# (train/studies/tracking_ablation.yaml). Changed from ddpg_eh_tracking, and why: only learner: jax.
ddpg:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.05
    relative_observation: true
    reference_preview: [2, 5, 10, 20]
    saturate_cost: false
    alive_bonus: 1.0
    x_error_weight: 0.5
    velocity_error_weight: 0.3
    theta_weight: 0.2
    theta_dot_weight: 0.05
    action_weight: 0.05
    action_rate_weight: 0.1
    x_precision_weight: 0.5
    x_precision_scale: 0.1
  backend: analytic
  n_envs: 16
  wrappers:
    - reference_sampler: {paper_probability: 0.2}
    - start_states: {theta: 0.04, theta_dot: 0.1, x: 0.02}
    - robot_randomization: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}
    - push: {impulse: [0.01, 0.04], probability: 0.5}
    - observation_noise: {}
  n_timesteps: 500000             # the tracking protocol's budget (the ablation's x1)
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate_actor: 1.0e-4
  learning_rate_critic: 1.0e-3
  buffer_size: 1000000
  gamma: 0.98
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
  eval_episodes: 2
  checkpoint_freq: 100000
  stop_on_success: false
