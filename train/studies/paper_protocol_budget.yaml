# The paper protocol at the paper's own budgets, on the jitted learner (learner: jax; issue "The paper at
# its own budgets"): the four variants under ONE common reward (the env's default), the tuned settings x
# 10 seeds and the paper's settings x 3, every run at least the paper's steps (PPO 1e7 at 0.01 s: the
# paper's 10,015 episodes x 1,000; DDPG 2e6 at 0.05 s: 9,457 x 200) and not stopped at its first success.
# Trained on the analytic model's JAX env, evaluated in PyBullet as every other protocol.
# PPO first (a run takes ~3 min on one core, DDPG's ~10): "does EH help PPO" is answered first.
#   ewip study train/studies/paper_protocol_budget.yaml --out runs/paper_protocol_budget --max-concurrent 1
name: paper_protocol_budget
description: ddpg, ddpg_eh, ppo, ppo_eh at the paper's budgets (jax learner); tuned x 10 seeds, paper x 3
seeds: 10
variants:
  ppo_eh:
    config: ../configs/ppo_eh_tuned_fast.yaml
  ppo:
    config: ../configs/ppo_tuned_fast.yaml
  ddpg_eh:
    config: ../configs/ddpg_eh_tuned_fast.yaml
  ddpg:
    config: ../configs/ddpg_tuned_fast.yaml
  ppo_eh_paper:
    config: ../configs/ppo_eh_paper_fast.yaml
    seeds: 3
  ddpg_eh_paper:
    config: ../configs/ddpg_eh_paper_fast.yaml
    seeds: 3
  ppo_paper:
    config: ../configs/ppo_paper_fast.yaml
    seeds: 3
  ddpg_paper:
    config: ../configs/ddpg_paper_fast.yaml
    seeds: 3
