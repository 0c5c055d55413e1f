# Issue 29, part 1b: do the jitted learners (learner: jax) learn as Stable-Baselines3's do? The same config
# with learner: sb3 and learner: jax (train/configs/compare/: each pair differs only in that line), 5 seeds
# each, for PPO-EH (2,048,000 env steps) and DDPG-EH (300,000), on the analytic model, every run to its
# full budget (stop_on_success: false). The learning curves (the training evaluation on the paper
# trajectory) and the final models' PyBullet judgement: docs/training.md, "Do the jitted learners learn
# as SB3's do?". The slowest runs (SB3 DDPG, ~10 min each) first, so two workers finish together.
#   ewip study train/studies/learner_parity.yaml --out runs/learner_parity --max-concurrent 2
name: learner_parity
description: PPO-EH and DDPG-EH, learner sb3 against learner jax, same config, 5 seeds each
seeds: 5
variants:
  ddpg_eh_sb3:
    config: ../configs/compare/ddpg_eh_sb3.yaml
  ppo_eh_sb3:
    config: ../configs/compare/ppo_eh_sb3.yaml
  ddpg_eh_jax:
    config: ../configs/compare/ddpg_eh_jax.yaml
  ppo_eh_jax:
    config: ../configs/compare/ppo_eh_jax.yaml
