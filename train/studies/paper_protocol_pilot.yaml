# A pilot of the paper protocol, DDPG half (the PPO half is paper_protocol_pilot_ppo.yaml; the two
# run side by side on the 2 cores): both DDPG variants under one common reward (the env's default),
# tuned hyperparameters, 5 seeds each, a fixed budget per run (not stopped at the first success:
# the run's best successful evaluation is exported). 40k env steps (~4 min at ~170 steps/s).
#   ewip study train/studies/paper_protocol_pilot.yaml --out runs/pilot --max-concurrent 1
# The full protocol (10 + 3 seeds per variant) is paper_protocol.yaml.
name: paper_protocol_pilot
description: ddpg, ddpg_eh; tuned configs, default reward, 5 seeds, 40k env steps
seeds: 5
overrides:
  ddpg: {n_timesteps: 40000, stop_on_success: false, eval_freq: 5000, checkpoint_freq: 20000}
variants:
  ddpg:
    config: ../configs/ddpg_tuned.yaml
  ddpg_eh:
    config: ../configs/ddpg_eh_tuned.yaml
