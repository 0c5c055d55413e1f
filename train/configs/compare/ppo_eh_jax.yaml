# The learner-parity pair for PPO-EH (issue 29, part 1b; train/studies/learner_parity.yaml): ppo_eh_sb3.yaml
# (see there for the settings, and why) on the jitted learner: the pair differs only in the learner line.
extends: ppo_eh_sb3.yaml
ppo:
  learner: jax
