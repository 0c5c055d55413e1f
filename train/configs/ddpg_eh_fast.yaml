# ddpg_eh_analytic on the jitted learner (learner: jax): the same task, reward, env settings, network and
# DDPG settings, trained by ewip_bullet.training.jax.offpolicy on the JAX env as one jitted program, the
# 1 M-transition replay buffer in the program's state; evaluations still run in PyBullet.
# Changed from ddpg_eh_analytic, and why: only learner: jax.
extends: ddpg_eh_analytic.yaml
ddpg:
  learner: jax
