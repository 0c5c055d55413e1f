# DDPG-EH for the tracking protocol: ppo_eh_tracking_v2's task, observation, reward and domain
# randomization, with DDPG on 16 analytic robots (ddpg_eh_analytic's settings) at the paper's DDPG
# control period (0.05 s), so the preview offsets are 2, 5, 10, 20 steps (the same 0.1-1 s ahead).
# Changed from ddpg_eh_analytic, and why: the tracking protocol's env (see ppo_eh_tracking_v2);
# gamma 0.98 (a 2.5 s horizon at 0.05 s); action_rate_weight 0.1 (an action change at 0.05 s is
# five of PPO's steps); no stop at the first success.
extends: ddpg_eh_analytic.yaml
ddpg:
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
  wrappers:
    - reference_sampler: {paper_probability: 0.2}
    - start_states: {theta: 0.04, theta_dot: 0.1, x: 0.02}
    - robot_randomization: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}
    - push: {impulse: [0.01, 0.04], probability: 0.5}
    - observation_noise: {}
  n_timesteps: 500000             # ~11 min on one core (~800 env steps/s: 4 updates per 16 steps)
  gamma: 0.98
  eval_freq: 50000
  eval_episodes: 2
  checkpoint_freq: 100000
  stop_on_success: false
