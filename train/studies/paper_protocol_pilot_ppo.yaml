# A pilot of the paper protocol, PPO half (the DDPG half is paper_protocol_pilot.yaml): both PPO
# variants under one common reward (the env's default), tuned hyperparameters, 5 seeds each, a
# fixed budget of 300k env steps per run (~2.5 min at ~2,000 steps/s), not stopped at the first
# success (the run's best successful evaluation is exported).
#   ewip study train/studies/paper_protocol_pilot_ppo.yaml --out runs/pilot_ppo --max-concurrent 1
name: paper_protocol_pilot_ppo
description: ppo, ppo_eh; tuned configs, default reward, 5 seeds, 300k env steps
seeds: 5
overrides:
  ppo: {n_timesteps: 300000, stop_on_success: false, eval_freq: 20000, checkpoint_freq: 100000}
variants:
  ppo:
    config: ../configs/ppo_tuned.yaml
  ppo_eh:
    config: ../configs/ppo_eh_tuned.yaml
