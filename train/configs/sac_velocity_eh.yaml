# SAC on the two-wheeled robot's velocity task, EWIP2-Velocity-EH-v0: ppo_velocity_eh.yaml's task, env and
# evaluation (random joystick schedules of v, omega and h, the default VelocityReward, the env's start noise,
# judged in training on the command suite the LQR and the MPC are judged on), with Stable-Baselines3's SAC.
# Settings: RL Zoo's SAC for the PyBullet locomotion envs (lr 7.3e-4, batch 256, tau 0.02, train_freq 8 with
# 8 gradient steps, 10 k random steps first, entropy tuned automatically, initial log std -3), gamma 0.99 as
# the PPO twin's (a 1 s horizon at 100 Hz), a 256-256 network, normalised observations only. Domain
# randomization, which the PPO twin trained without: each episode's robot (bobs' mass ±20 %, the ground's
# friction ±30 %, as the planar tracking protocol's), the planar robot's sensor noise per side, and a push on
# the body in half the episodes (0.02-0.08 N s, twice the planar robot's for twice its mass). The training
# evaluation runs on the nominal robot without them (ewip_bullet.robots.ewip2.learning.TRAINING_ONLY).
sac:
  env_id: EWIP2-Velocity-EH-v0
  env_kwargs:
    control_dt: 0.01              # the controllers' 100 Hz (the env's default)
    randomize: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}
    sensor_noise: true
    push: {impulse: [0.02, 0.08], probability: 0.5}
  n_timesteps: 1000000
  learning_rate: 7.3e-4
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.99
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  ent_coef: auto
  normalize: {norm_obs: true, norm_reward: false}
  policy_kwargs: {net_arch: [256, 256], log_std_init: -3.0}
  eval_freq: 50000
  checkpoint_freq: 50000
  torch_threads: 1
  stop_on_success: false
