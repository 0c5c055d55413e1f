# The paper protocol: the four variants under ONE common reward (the env's default), each with
# its tuned hyperparameters x 5 seeds, and with the paper's own hyperparameters
# (train/configs/{ddpg,ddpg_eh,ppo,ppo_eh}.yaml) x 3 seeds: 32 runs, all from one commit.
# The no-EH tuned configs are ddpg_tuned / ppo_tuned (default reward), not the shaped-reward
# configs that trained the earlier ddpg / ppo: variants trained on different rewards confound
# "does EH help".
# Budget: every run of an algorithm gets the same fixed budget, tuned or paper settings alike
# (DDPG 40k env steps, ~3 min; PPO 300k, ~2.5 min, PyBullet, one core), and is not stopped at its
# first success: the run's best successful evaluation (else its last model) is exported. The paper
# trained for ~1.9e6 (DDPG) and ~1e7 (PPO) steps in Simulink, out of reach here (PyBullet DDPG runs
# at ~170 env steps/s on one core): the paper-settings rows answer "what do the paper's settings
# give on our budget", not "what did the paper get".
# Variant names: <variant> = tuned, <variant>_paper = the paper's settings.
#   ewip study train/studies/paper_protocol.yaml --out runs/paper_protocol --max-concurrent 1
#   ewip stats runs/paper_protocol ...   (see docs/training.md)
name: paper_protocol
description: ddpg, ddpg_eh, ppo, ppo_eh; tuned configs x 5 seeds, paper configs x 3 seeds, fixed budgets
seeds: 5
overrides:
  ddpg: {n_timesteps: 40000, stop_on_success: false, eval_freq: 5000, checkpoint_freq: 20000}
  ppo: {n_timesteps: 300000, stop_on_success: false, eval_freq: 20000, checkpoint_freq: 100000}
variants:
  ddpg:
    config: ../configs/ddpg_tuned.yaml
  ddpg_eh:
    config: ../configs/ddpg_eh_tuned.yaml
  ppo:
    config: ../configs/ppo_tuned.yaml
  ppo_eh:
    config: ../configs/ppo_eh_tuned.yaml
  ddpg_paper:
    config: ../configs/ddpg.yaml
    seeds: 3
  ddpg_eh_paper:
    config: ../configs/ddpg_eh.yaml
    seeds: 3
  ppo_paper:
    config: ../configs/ppo.yaml
    seeds: 3
  ppo_eh_paper:
    config: ../configs/ppo_eh.yaml
    seeds: 3
