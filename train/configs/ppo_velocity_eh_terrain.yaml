# ppo_velocity_eh.yaml on terrain: each episode's ground drawn from every family (slopes up and down, side
# slopes, rough ground, a step across the path) at full difficulty (docs/terrain.md: slopes to 10 deg, bumps to
# 2 cm, steps of 2-5 cm), from the first step; the pair without a curriculum of ppo_velocity_eh_curriculum.yaml.
extends: ppo_velocity_eh.yaml
ppo:
  env_kwargs:
    terrain: {families: [slope, side_slope, rough, step], difficulty: 1.0}
