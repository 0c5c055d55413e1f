# EWIP-Jump-v0: PPO on randomized steps, 3 seeds, in PyBullet (issue "Jumping with the extendable link"):
# ppo_jump_bc, PPO warm-started by behaviour cloning + DAgger of the scripted jump (the shipped
# policies/ppo_jump is its seed 1; docs/jump.md), and ppo_jump, plain PPO from scratch (a local optimum:
# it avoids the step).
#   ewip study train/studies/jump.yaml --out runs/jump --max-concurrent 1 --only ppo_jump_bc
name: jump
description: PPO on EWIP-Jump-v0 (randomized 2-5 cm steps), warm-started and from scratch, 3 seeds
seeds: 3
num_cpus: 2
variants:
  ppo_jump_bc:
    config: ../configs/ppo_jump_bc.yaml
  ppo_jump:
    config: ../configs/ppo_jump.yaml
