# ppo_eh_tuned on the batched analytic backend: the same task and reward, N robots at once.
# Changed from ppo_eh_tuned, and why:
ppo:
  env_id: EWIP-EH-v0
  env_kwargs:
    control_dt: 0.01
  backend: analytic               # changed: the no-slip model, 128 robots stepped as arrays (model_invalid
  n_envs: 128                     # ends an episode where PyBullet's wheel would slip); evaluation stays in PyBullet
  n_timesteps: 20000000
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 3.0e-4
  gamma: 0.99
  n_steps: 32                     # x 128 robots = 4096 steps per rollout (was 2048)
  batch_size: 2048                # changed from 256: the learner is ~60 % of the time here; 20 larger
                                  # optimizer steps per rollout instead of 80 (benchmarks/RESULTS.md)
  n_epochs: 10
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs:
    log_std_init: -1.5            # changed from -1: exploration std 0.11 N·m, well below the torque at
                                  # which the wheel slips (0.42 N·m at rest), which ends an analytic episode
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 100000
  checkpoint_freq: 500000
  stop_on_success: true
