# ppo_eh_analytic on the jitted learner (learner: jax): the same task, reward, env settings, network and
# PPO settings, trained by ewip_bullet.training.jax.ppo on the JAX env (ewip_bullet.envs.jax_env) as one
# jitted program; evaluations still run in PyBullet. Changed from ppo_eh_analytic, and why:
#   - learner: jax (the point: ~10x the env steps per minute of SB3, benchmarks/RESULTS.md);
#   - use_sde: false: the jax learner has no gSDE; plain Gaussian exploration at the same log_std_init
#     (-1.5: std 0.22 in action units, 0.11 N*m, below the 0.42 N*m at which the wheel slips).
# Written as ppo_eh_tuned_fast.yaml, which has the same task, network and PPO settings but for these:
# 128 robots x 32 steps per rollout, batch 2048, 20 M steps, a stop at the first success.
extends: ppo_eh_tuned_fast.yaml
ppo:
  n_envs: 128
  n_timesteps: 20000000
  batch_size: 2048
  eval_freq: 100000
  checkpoint_freq: 500000
  stop_on_success: true
