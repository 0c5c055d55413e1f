# The learner-parity pair for DDPG-EH (issue 29, part 1b; train/studies/learner_parity.yaml): this file and
# ddpg_eh_jax.yaml (which extends it) differ only in the learner line. The settings are ddpg_eh_tuned_fast's (the paper
# protocol's DDPG-EH on the analytic model) with every learner setting written out:
#   - backend analytic, 16 robots per env step, then 4 updates of batch 256 (one per 4 transitions);
#   - Gaussian exploration noise 0.1, uniform actions for the first 5,000 steps, observation normalisation;
#   - 300,000 env steps (the SB3 learner's ~560 steps/s makes the paper's 2 M an hour a seed), evaluated every
#     10,000 steps on the paper trajectory, so both learners' curves share their x.
extends: ../ddpg_eh_tuned_fast.yaml
ddpg:
  learner: sb3
  n_timesteps: 300000
  eval_freq: 10000
  checkpoint_freq: 100000
