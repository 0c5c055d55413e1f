# The learner-parity pair for PPO-EH (issue 29, part 1b; train/studies/learner_parity.yaml): this file and
# ppo_eh_jax.yaml (which extends it) differ only in the learner line. The settings are ppo_eh_tuned_fast's (the paper protocol's
# PPO-EH on the analytic model: batch 256, which learns the trajectory at ~2 M steps) with every learner
# setting written out, so that no default of either learner decides anything:
#   - backend analytic, 64 robots x 32 steps = 2048 env steps per rollout, evaluations in PyBullet;
#   - use_sde: false in both (the jax learner has no gSDE): plain Gaussian exploration, log_std_init -1.5;
#   - SB3's PPO defaults stated: vf_coef 0.5, max_grad_norm 0.5, normalize_advantage, tanh;
#   - 2,048,000 env steps (1,000 rollouts; the issue's 2 M rounded up to whole rollouts), evaluated every
#     102,400 steps (50 rollouts) on the paper trajectory, so both learners' curves share their x.
extends: ../ppo_eh_tuned_fast.yaml
ppo:
  learner: sb3
  n_timesteps: 2048000
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_advantage: true
  policy_kwargs:
    log_std_init: -1.5
    activation_fn: tanh
    net_arch: {pi: [64, 64], vf: [64, 64]}
  eval_freq: 102400
  checkpoint_freq: 512000
