# SAC on the tracking protocol (the algorithm lever of train/studies/tracking_ablation.yaml): everything as
# ddpg_eh_tracking_fast.yaml (task, reward, randomization, network, budget), with SAC's own exploration:
#   - one learning_rate (3e-4, SB3's default) for actor, critics and entropy coefficient;
#   - ent_coef auto_0.1 and log_std_init -2 (std 0.135): random actions of std ~0.3 slip the wheel within
#     steps (docs/training.md), so SAC starts near DDPG's noise (0.1) and learns its entropy from there;
#   - no noise_type (SAC samples its own actions).
sac:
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
  learning_rate: 3.0e-4
  ent_coef: auto_0.1
  buffer_size: 1000000
  gamma: 0.98
  batch_size: 256
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 4
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -2.0
  eval_freq: 50000
  eval_episodes: 2
  checkpoint_freq: 100000
  stop_on_success: false
