# PPO-EH for the tracking protocol, second design (the first: ppo_eh_tracking*.yaml, docs/training.md).
# Any reference of the ReferenceFamily, with domain randomization, trained from scratch on the batched
# analytic backend (128 robots, ppo_eh_analytic's fast learner settings), judged in PyBullet.
# Changed from ppo_eh_tracking, and why:
#   - the reward is unsaturated (saturate_cost: false, alive_bonus 1.0): with the tanh the cost is flat
#     beyond ~0.5 m of lag, and the first design's policies lagged 0.3-1 m. Unsaturated, a 1 m lag still
#     earns 1 - 0.5 > 0 per step from the x term (surviving beats falling unless the pitch, velocity and
#     action terms are large too), and every cm of lag has a gradient;
#   - x_precision_weight 0.5 (exp(-(e_x/0.1 m)^2)): the |e_x| cost alone left the first design ~19 cm off
#     at the end of the paper trajectory (0.1 m is the success tolerance);
#   - action_rate_weight 0.2 and action_weight 0.05: smooth, economical torque (the issue's smoothness
#     and energy targets); theta_dot_weight 0.05 (from 0.25): moving needs pitch rate;
#   - plain Gaussian exploration at log_std -2 instead of gSDE (see use_sde);
#   - gamma 0.995 (a 2 s horizon: a move is prepared and a lag caught up over seconds).
ppo:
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
  n_timesteps: 12000000           # ~12 min on one core (with the other core busy)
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
