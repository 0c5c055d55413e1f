# ddpg_eh_tuned on the batched analytic backend: the same task and reward, 16 robots at once.
# Changed from ddpg_eh_tuned, and why:
extends: ddpg_eh_tuned.yaml
ddpg:
  backend: analytic               # changed: the no-slip model (model_invalid ends an episode where
  n_envs: 16                      # PyBullet's wheel would slip); 16 robots per env step; evaluation in PyBullet
  n_timesteps: 3000000
  batch_size: 256                 # changed from 128: 16 new transitions per env step
  gradient_steps: 4               # changed from 1: ... then 4 updates (1 update per 4 transitions, was 1 per 1)
  eval_freq: 20000
  checkpoint_freq: 200000
