# The paper protocol at the paper's budget (train/studies/paper_protocol_budget.yaml): ddpg_eh_tuned's task,
# reward and DDPG settings on the jitted learner (learner: jax, the JAX env of the analytic model, evaluated
# in PyBullet). Changed from ddpg_eh_tuned, and why:
#   - learner: jax, backend: analytic, 16 robots per env step and 4 updates after each (1 update per 4
#     transitions, as ddpg_eh_analytic), batch 256: ~3k env steps/s on one core, so the paper's ~1.9 M
#     steps take ~10 min.
ddpg:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.05
  backend: analytic
  n_envs: 16
  n_timesteps: 2000000
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate_actor: 1.0e-4
  learning_rate_critic: 1.0e-3
  buffer_size: 1000000
  gamma: 0.99
  batch_size: 256
  tau: 0.005
  learning_starts: 5000
  train_freq: 1
  gradient_steps: 4
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [128, 128]
  eval_freq: 50000
  checkpoint_freq: 200000
  stop_on_success: false
