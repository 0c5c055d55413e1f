# The paper's comparison with equal tuning effort at the budgets it is judged at (issue "equal-effort
# search on Ray Tune"): the paper's four variants plus SAC-EH and TD3-EH, each 48 trials of TPE with ASHA
# rungs at 1/9, 1/3 and 1 of the paper's budget (1e7 steps on-policy, 2e6 off-policy), under the paper's
# reward in the project's default reading (whether the cost saturates is searched), on the paper protocol's
# task (observation, EH, sample times, start distribution, termination: the base configs'). Each trial's
# final result is its exported model in PyBullet from 8 perturbed starts, drawn from seeds 20000+ (the
# seed runs are judged from 10000+, and trained from seeds 0-9, never the tune's training seed 1000).
#   ewip tune train/tunes/paper_tuned.yaml --out runs/paper_tuned --max-concurrent 2
# PPO first: its trials take minutes, the off-policy ones tens of minutes.
name: paper_tuned
description: ddpg, ddpg_eh, ppo, ppo_eh, sac_eh, td3_eh in the paper protocol; 48 trials each at the paper's budgets
trials: 48
sampler_seed: 0
train_seed: 1000
reduction_factor: 3
grace_fraction: 0.1111111111
judge: {starts: 8, seed_base: 20000}
variants:
  ppo_eh:
    config: ../configs/ppo_eh_tuned_fast.yaml
    space: ../spaces/ppo.yaml
  ppo:
    config: ../configs/ppo_tuned_fast.yaml
    space: ../spaces/ppo.yaml
  ddpg_eh:
    config: ../configs/ddpg_eh_tuned_fast.yaml
    space: ../spaces/ddpg.yaml
  ddpg:
    config: ../configs/ddpg_tuned_fast.yaml
    space: ../spaces/ddpg.yaml
  sac_eh:
    config: ../configs/sac_eh_fast.yaml
    space: ../spaces/sac.yaml
  td3_eh:
    config: ../configs/td3_eh_fast.yaml
    space: ../spaces/td3.yaml
