# ddpg_eh_analytic on the jitted learner (learner: jax): the same task, reward, env settings, network and
# DDPG settings, trained by ewip_bullet.training.fast.offpolicy on the JAX env as one jitted program, the
# 1 M-transition replay buffer in the program's state; evaluations still run in PyBullet.
# Changed from ddpg_eh_analytic, and why: only learner: jax.
ddpg:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.05
  backend: analytic
  n_envs: 16
  n_timesteps: 3000000
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate_actor: 1.0e-4
  learning_rate_critic: 1.0e-3
  buffer_size: 1000000
  gamma: 0.99
  batch_size: 256
  tau: 0.005
  learning_starts: 5000
  train_freq: 1                   # one env step of 16 robots ...
  gradient_steps: 4               # ... then 4 updates
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [128, 128]
  eval_freq: 20000
  checkpoint_freq: 200000
  stop_on_success: true
