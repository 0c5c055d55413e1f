# The learner-parity pair for DDPG-EH (issue 29, part 1b; train/studies/learner_parity.yaml): ddpg_eh_sb3.yaml
# (see there for the settings, and why) on the jitted learner: the pair differs only in the learner line.
extends: ddpg_eh_sb3.yaml
ddpg:
  learner: jax
