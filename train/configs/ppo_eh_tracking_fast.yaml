# The tracking protocol's PPO-EH (ppo_eh_tracking_v2.yaml: its task, reward, domain randomization, network
# and budget) on the jitted learner, the base of the tracking ablation (train/studies/tracking_ablation.yaml).
# Changed from ppo_eh_tracking_v2, and why: only learner: jax (the JAX env of the same analytic model, its
# disturbances drawn from the same definitions; ~3x the SB3 path's env steps per second on one core), so that
# the ablation's budgets (x1, x4, x16 of 12 M steps) take minutes to hours rather than days.
ppo:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.01
    relative_observation: true    # x - x_ref in place of x, 0 in place of phi (no memorising one trajectory)
    reference_preview: [10, 25, 50, 100]   # x_ref 0.1, 0.25, 0.5, 1 s ahead, minus x
    saturate_cost: false
    alive_bonus: 1.0
    x_error_weight: 0.5
    velocity_error_weight: 0.3
    theta_weight: 0.2
    theta_dot_weight: 0.05
    action_weight: 0.05
    action_rate_weight: 0.2
    x_precision_weight: 0.5
    x_precision_scale: 0.1
  backend: analytic
  n_envs: 128
  wrappers:                       # the tracking protocol's task and its domain randomization
    - reference_sampler: {paper_probability: 0.2}   # the default family; the paper trajectory 1 in 5
    - start_states: {theta: 0.04, theta_dot: 0.1, x: 0.02}   # twice the evaluation's start noise
    - robot_randomization: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}   # the robustness range
    - push: {impulse: [0.01, 0.04], probability: 0.5}   # up to the robustness scenario's 0.04 N*s
    - observation_noise: {}                             # the default sensor noise (NOISE_STD)
  n_timesteps: 12000000           # the tracking protocol's budget (the ablation's x1)
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 3.0e-4
  gamma: 0.995
  n_steps: 32                     # x 128 robots = 4096 steps per rollout
  batch_size: 2048
  n_epochs: 10
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: false                  # changed from true: gSDE's noise (std ~1 from 64 tanh features at
                                  # log_std -1.5) slammed the link into its stops and slipped the wheel:
                                  # every training episode ended (model_invalid) within 10 steps
  policy_kwargs:
    log_std_init: -2.0            # std 0.135: 0.07 N*m, 0.7 N. Random actions of std 0.3 slip the wheel
                                  # within 8 steps on average
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 1000000              # a PyBullet evaluation on the paper trajectory costs ~2 s
  eval_episodes: 2
  checkpoint_freq: 1000000
  stop_on_success: false          # the paper trajectory is one member of the task, not the goal
