# The paper protocol at the paper's budget (train/studies/paper_protocol_budget.yaml): ddpg_eh_tuned's task,
# reward and DDPG settings on the jitted learner (learner: jax, the JAX env of the analytic model, evaluated
# in PyBullet). Written as ddpg_eh_fast (ddpg_eh_tuned on the analytic backend, on the jitted learner) at the
# paper's budget: 2 M steps, evaluated every 50k, no stop at the first success. Changed from ddpg_eh_tuned, and why:
#   - learner: jax, backend: analytic, 16 robots per env step and 4 updates after each (1 update per 4
#     transitions, as ddpg_eh_analytic), batch 256: ~3k env steps/s on one core, so the paper's ~1.9 M
#     steps take ~10 min.
extends: ddpg_eh_fast.yaml
ddpg:
  n_timesteps: 2000000
  eval_freq: 50000
  stop_on_success: false
