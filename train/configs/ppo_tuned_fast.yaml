# The paper protocol at the paper's budget (train/studies/paper_protocol_budget.yaml): ppo_tuned's task and
# reward (the env's default) on the jitted learner (learner: jax, the JAX env of the analytic model,
# evaluated in PyBullet). Changed from ppo_tuned, and why:
#   - learner: jax, backend: analytic, 64 robots x 32 steps = 2048 per rollout (as ppo_tuned's 8 x 256):
#     ~45k env steps/s on one core, so the paper's 10 M steps take minutes, not days;
#   - no gSDE (the jax learner has none): plain Gaussian exploration at log_std_init -1.5 (std 0.22 in
#     action units: 0.11 N*m, below the 0.42 N*m that slips the wheel and ends an analytic episode);
#   - batch 256 and 10 epochs as ppo_tuned (a trial of ppo_eh_fast's batch 2048 balanced but never
#     followed the move in 5 M steps; batch 256 succeeded at 1.8 M).
ppo:
  learner: jax
  env_id: EWIP-v0
  env_kwargs:
    control_dt: 0.01
  backend: analytic
  n_envs: 64
  n_timesteps: 10000000
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 3.0e-4
  gamma: 0.99
  n_steps: 32
  batch_size: 256
  n_epochs: 10
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: false
  policy_kwargs:
    log_std_init: -1.5
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 500000
  checkpoint_freq: 1000000
  stop_on_success: false
