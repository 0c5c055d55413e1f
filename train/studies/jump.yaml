# EWIP-Jump-v0: PPO on randomized steps, 3 seeds, in PyBullet (issue "Jumping with the extendable link").
#   ewip study train/studies/jump.yaml --out runs/jump --max-concurrent 1
name: jump
description: PPO on EWIP-Jump-v0 (randomized 2-5 cm steps), 3 seeds
seeds: 3
num_cpus: 2
variants:
  ppo_jump:
    config: ../configs/ppo_jump.yaml
