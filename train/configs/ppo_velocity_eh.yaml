# PPO on the two-wheeled robot's velocity task, EWIP2-Velocity-EH-v0 (docs/two_wheel.md, "Learning"): random
# joystick schedules of v, omega and h (CommandFamily's holds, steps, ramps, turns in place and S-curves, 8 s
# episodes), the default VelocityReward, the env's start noise; judged in training on the command suite that
# the LQR and the MPC are judged on. Settings: RL Zoo's PPO defaults for continuous control (n_steps 2048,
# batch 64, 10 epochs, lr 3e-4, GAE 0.95), normalised observations and rewards, and a smaller initial action
# noise (std 0.37 of the actuator limits: at std 1 a balancing robot falls in a few steps).
ppo:
  env_id: EWIP2-Velocity-EH-v0
  env_kwargs:
    control_dt: 0.01              # the controllers' 100 Hz (the env's default)
  n_timesteps: 3000000
  learning_rate: 3.0e-4
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  normalize: {norm_obs: true, norm_reward: true}
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}
  eval_freq: 100000
  checkpoint_freq: 100000
  torch_threads: 1
  stop_on_success: false
