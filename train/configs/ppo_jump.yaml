# PPO on EWIP-Jump-v0 (the paper's trajectory with a step up across the path; PyBullet only), on
# randomized steps: h in 2-5 cm, the edge within +-0.2 m of x = 1 m. Settings are ppo_eh_tuned's, but
# for the env (and 2 subprocess envs, one per core: PyBullet steps cost more than the IPC here).
ppo:
  env_id: EWIP-Jump-v0
  env_kwargs:
    control_dt: 0.01
  wrappers:
    - step_randomization: {height: [0.02, 0.05], edge: [-0.2, 0.2]}
  n_timesteps: 5000000
  n_envs: 2
  vec_env: subproc
  normalize: {norm_obs: true, norm_reward: true}
  learning_rate: 3.0e-4
  gamma: 0.99
  n_steps: 1024                   # x 2 envs = 2048 steps per rollout
  batch_size: 256
  n_epochs: 10
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs:
    log_std_init: -1.0
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 50000
  checkpoint_freq: 200000
  stop_on_success: false
