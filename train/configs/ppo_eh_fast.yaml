# ppo_eh_analytic on the jitted learner (learner: jax): the same task, reward, env settings, network and
# PPO settings, trained by ewip_bullet.training.fast.ppo on the JAX env (ewip_bullet.envs.jax_env) as one
# jitted program; evaluations still run in PyBullet. Changed from ppo_eh_analytic, and why:
#   - learner: jax (the point: ~10x the env steps per minute of SB3, benchmarks/RESULTS.md);
#   - use_sde: false: the jax learner has no gSDE; plain Gaussian exploration at the same log_std_init
#     (-1.5: std 0.22 in action units, 0.11 N*m, below the 0.42 N*m at which the wheel slips).
ppo:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.01
  backend: analytic
  n_envs: 128
  n_timesteps: 20000000
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 3.0e-4
  gamma: 0.99
  n_steps: 32                     # x 128 robots = 4096 steps per rollout
  batch_size: 2048
  n_epochs: 10
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: false
  policy_kwargs:
    log_std_init: -1.5
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 100000
  checkpoint_freq: 500000
  stop_on_success: true
