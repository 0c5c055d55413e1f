# The paper's DDPG settings (ddpg_eh.yaml) on the jitted learner, for the paper protocol at the paper's budget.
# Changed from ddpg_eh.yaml, and why: learner: jax, backend: analytic, 16 robots per env step and 4 updates
# after each (one update per 4 transitions, as the tuned configs; the paper's one per transition would
# take ~2 M updates of the 400-300 networks, ~1.5 h a run on one core).
ddpg:
  learner: jax
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.05
  backend: analytic
  n_envs: 16
  n_timesteps: 2000000
  learning_rate_actor: 1.0e-5
  learning_rate_critic: 1.0e-4
  buffer_size: 1000000
  gamma: 0.99
  batch_size: 64
  tau: 0.001
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 4
  noise_type: ornstein-uhlenbeck
  noise_std: 0.3
  policy_kwargs:
    net_arch: [400, 300]
  eval_freq: 50000
  checkpoint_freq: 200000
  stop_on_success: false
