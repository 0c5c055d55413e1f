# PPO on EWIP-Jump-v0 (the paper's trajectory with a step up across the path; PyBullet only), on
# randomized steps: h in 2-5 cm, the edge within +-0.2 m of x = 1 m. Settings are ppo_eh_tuned's, but
# for the env (and 2 subprocess envs, one per core: PyBullet steps cost more than the IPC here).
extends: ppo_eh_tuned.yaml
ppo:
  env_id: EWIP-Jump-v0
  wrappers:
    - step_randomization: {height: [0.02, 0.05], edge: [-0.2, 0.2]}
  n_timesteps: 5000000
  n_envs: 2
  vec_env: subproc
  n_steps: 1024                   # x 2 envs = 2048 steps per rollout
  eval_freq: 50000
  stop_on_success: false
