# Fine-tuning of ppo_eh_tracking_reward: run with --init-from its best checkpoint exported (3 M steps, the
# best PyBullet paper-trajectory evaluation before that run degraded). Task, observation and reward are
# ppo_eh_tracking_reward's (see there and ppo_eh_tracking for the changes and why). Changed, and why:
#   with --init-from, gSDE's noise scales with the trained actor's features: ppo_eh_tracking_reward's first
#   episodes lasted 4 steps (the wheel slipped: model_invalid) and the run degraded after 3 M steps while most
#   training episodes ended that way. Here: plain Gaussian noise, small and state-independent, and a lower
#   learning rate.
ppo:
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.01
    relative_observation: true    # new: x - x_ref in place of x, 0 in place of phi. The dynamics depend on
                                  # neither; with them a policy memorises one trajectory (earlier runs did)
    reference_preview: [10, 25, 50, 100]
                                  # new: x_ref(t + p*0.01 s) - x at 0.1, 0.25, 0.5 and 1 s ahead. A departure
                                  # from the paper's eq. 28 (the MPC has a preview too): a move that starts
                                  # with a velocity step is announced before it starts, so the policy can
                                  # lean into it instead of falling at each first move
    x_error_weight: 0.3           # changed from 0.75, with alive_bonus 0.5: the cost of a 1 m lag is 0.3 of a
    velocity_error_weight: 0.25   # saturation level of 0.5 (tanh 0.6), so the reward still rises as the lag shrinks
    alive_bonus: 0.5              # changed from 0.3 (the level the cost saturates at); a fall (50) = 100 steps
  backend: analytic
  n_envs: 32
  wrappers:                       # new: the tracking protocol's task and its domain randomization
    - reference_sampler: {paper_probability: 0.2}   # the default family (holds 0.5-3 s, moves 0.3-3 m at
                                                    # 0.1-0.8 m/s, 1-3 segments); the paper trajectory 1 in 5
    - start_states: {theta: 0.04, theta_dot: 0.1, x: 0.02}   # twice the evaluation's start noise
    - robot_randomization: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}   # the robustness scenarios' range
    - push: {impulse: [0.01, 0.04], probability: 0.5}   # up to the robustness scenario's 0.04 N*s, mid-run
    - observation_noise: {}                             # the default sensor noise (NOISE_STD)
  n_timesteps: 30000000           # an upper bound: runs are cut by --max-minutes
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 1.0e-4          # changed from 3e-4: fine-tuning
  gamma: 0.995                   # changed from 0.99: a 2 s horizon (catching up a lag takes seconds)
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: false                  # changed from true (see above)
  policy_kwargs:
    log_std_init: -2.5            # changed from -1.5: std 0.08 (0.04 N*m), state-independent
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 1000000              # changed from 100000: a PyBullet evaluation costs ~2 s of the one core
  eval_episodes: 2                # changed from 1: from rest and from start noise
  checkpoint_freq: 1000000
  stop_on_success: false          # changed: the paper trajectory is one member of the task, not the goal
