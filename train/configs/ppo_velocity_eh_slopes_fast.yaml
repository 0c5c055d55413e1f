# ppo_velocity_eh_fast.yaml on inclines: each episode on a slope (up or down along the robot's start heading) or
# a side slope, |angle| uniform in [0, 10 deg] (terrain.Slope.draw / SideSlope.draw at difficulty 1), the JAX
# env's model written in the incline's frame (ewip_bullet.envs.jax_ewip2_env). Its training evaluation runs the
# command suite in PyBullet on terrains drawn the same way (learning.evaluate keeps the terrain). For the
# issue's slope targets (docs/terrain.md); rough ground and the step are PyBullet's, and not in here.
extends: ppo_velocity_eh_fast.yaml
ppo:
  env_kwargs:
    terrain: {families: [slope, side_slope], difficulty: 1.0}
