# The paper's DDPG settings (ddpg_eh.yaml) on the jitted learner, for the paper protocol at the paper's budget.
# Changed from ddpg_eh.yaml, and why: learner: jax, backend: analytic, 16 robots per env step and 4 updates
# after each (one update per 4 transitions, as the tuned configs; the paper's one per transition would
# take ~2 M updates of the 400-300 networks, ~1.5 h a run on one core).
extends: ddpg_eh.yaml
ddpg:
  learner: jax
  backend: analytic
  n_envs: 16
  gradient_steps: 4
  eval_freq: 50000
  checkpoint_freq: 200000
  stop_on_success: false
