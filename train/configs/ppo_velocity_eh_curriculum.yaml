# ppo_velocity_eh_terrain.yaml with the env's terrain curriculum (docs/terrain.md): the grounds start at
# difficulty 0 (level slopes and ground, a 2 cm step) and each env draws its next one 0.1 harder after an
# episode run to its end within
# 0.15 m/s RMS of the commanded speed, 0.1 easier after a fall. The training evaluation draws at difficulty 0
# (the configured one), so the judgement of terrain is eval/two_wheel_terrain.yaml's.
extends: ppo_velocity_eh_terrain.yaml
ppo:
  env_kwargs:
    terrain: {families: [slope, side_slope, rough, step], difficulty: 0.0, curriculum: {step: 0.1, rms_v: 0.15}}
