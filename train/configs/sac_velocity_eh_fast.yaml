# sac_velocity_eh.yaml on the jitted learner: the two-wheeled robot's analytic model in JAX
# (ewip_bullet.envs.jax_ewip2_env, flat ground), evaluated in PyBullet on the command suite as the SB3 twin is.
# Changed from sac_velocity_eh, and why:
#   - learner: jax, backend: analytic, 16 robots per vector step and 4 updates after each (one per 4
#     transitions, as the planar ddpg_eh_fast; the SB3 twin's train_freq 8 / gradient_steps 8 is one per
#     transition, which the jitted learner's train_freq: 1 cannot express with 16 robots at the same cost);
#   - no push: the body push is PyBullet's (the JAX env refuses it); the robot randomization and the sensor
#     noise are kept, drawn as the numpy env draws them (a bank of 256 robots).
extends: sac_velocity_eh.yaml
sac:
  learner: jax
  backend: analytic
  n_envs: 16
  env_kwargs:
    control_dt: 0.01
    randomize: {bob_mass: [0.8, 1.2], ground_friction: [0.7, 1.3]}
    sensor_noise: true
    push: null                    # the base's push: refused here
  train_freq: 1
  gradient_steps: 4
