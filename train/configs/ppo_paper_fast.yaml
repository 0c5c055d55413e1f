# The paper's PPO settings (ppo.yaml) on the jitted learner, for the paper protocol at the paper's budget.
# Changed from ppo.yaml, and why: learner: jax, backend: analytic, 16 robots x 32 steps = 512 per rollout
# (the paper's / MATLAB's ExperienceHorizon 512, from 16 robots instead of one); log_std_init 0 is SB3's
# and MATLAB's default initial exploration.
ppo:
  learner: jax
  env_id: EWIP-v0
  env_kwargs:
    control_dt: 0.01
  backend: analytic
  n_envs: 16
  n_timesteps: 10000000
  learning_rate: 1.0e-4
  gamma: 0.99
  n_steps: 32
  batch_size: 128
  n_epochs: 3
  clip_range: 0.2
  ent_coef: 0.01
  gae_lambda: 0.95
  eval_freq: 500000
  checkpoint_freq: 1000000
  stop_on_success: false
