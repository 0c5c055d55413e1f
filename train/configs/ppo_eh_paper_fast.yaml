# The paper's PPO settings (ppo_eh.yaml) on the jitted learner, for the paper protocol at the paper's budget.
# Changed from ppo_eh.yaml, and why: learner: jax, backend: analytic, 16 robots x 32 steps = 512 per rollout
# (the paper's / MATLAB's ExperienceHorizon 512, from 16 robots instead of one); log_std_init 0 is SB3's
# and MATLAB's default initial exploration.
extends: ppo_eh.yaml
ppo:
  learner: jax
  backend: analytic
  n_envs: 16
  n_steps: 32
  eval_freq: 500000
  checkpoint_freq: 1000000
  stop_on_success: false
