# ddpg_eh_tuned on the batched analytic backend: the same task and reward, 16 robots at once.
# Changed from ddpg_eh_tuned, and why:
ddpg:
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.05
  backend: analytic               # changed: the no-slip model (model_invalid ends an episode where
  n_envs: 16                      # PyBullet's wheel would slip); 16 robots per env step; evaluation in PyBullet
  n_timesteps: 3000000
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate_actor: 1.0e-4
  learning_rate_critic: 1.0e-3
  buffer_size: 1000000
  gamma: 0.99
  batch_size: 256                 # changed from 128: 16 new transitions per env step
  tau: 0.005
  learning_starts: 5000
  train_freq: 1                   # one env step of 16 robots ...
  gradient_steps: 4               # changed from 1: ... then 4 updates (1 update per 4 transitions, was 1 per 1)
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [128, 128]
  eval_freq: 20000
  checkpoint_freq: 200000
  stop_on_success: true
