# A pilot of the paper protocol that fits one core for ~45 min: the four variants under one
# common reward (the env's default), tuned hyperparameters, 3 seeds each, a fixed budget per
# run (not stopped at the first success: the run's best successful evaluation is exported).
# DDPG: 40k env steps (~4 min at ~170 steps/s); PPO: 400k env steps (~3.5 min at ~2,000 steps/s).
#   ewip study train/studies/paper_protocol_pilot.yaml --out runs/pilot --max-concurrent 1
# The full protocol (10 + 3 seeds per variant) is paper_protocol.yaml.
name: paper_protocol_pilot
description: ddpg, ddpg_eh, ppo, ppo_eh; tuned configs, default reward, 3 seeds, fixed budgets
seeds: 3
overrides:
  ddpg: {n_timesteps: 40000, stop_on_success: false, eval_freq: 5000, checkpoint_freq: 20000}
  ppo: {n_timesteps: 400000, stop_on_success: false, eval_freq: 20000, checkpoint_freq: 200000}
variants:
  ddpg:
    config: ../configs/ddpg_tuned.yaml
  ddpg_eh:
    config: ../configs/ddpg_eh_tuned.yaml
  ppo:
    config: ../configs/ppo_tuned.yaml
  ppo_eh:
    config: ../configs/ppo_eh_tuned.yaml
