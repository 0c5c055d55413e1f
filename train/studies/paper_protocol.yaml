# The paper protocol: the four variants under ONE common reward (the env's default), each with
# its tuned hyperparameters x 10 seeds, and with the paper's own hyperparameters
# (train/configs/{ddpg,ddpg_eh,ppo,ppo_eh}.yaml) x 3 seeds. 52 runs. The no-EH tuned configs are
# ddpg_tuned / ppo_tuned (default reward), not the shaped-reward configs that trained the shipped
# ddpg / ppo: comparing variants trained on different rewards confounds "does EH help".
# Variant names: <variant> = tuned, <variant>_paper = the paper's settings.
#   ewip study train/studies/paper_protocol.yaml --out runs/paper_protocol [--address auto]
name: paper_protocol
description: ddpg, ddpg_eh, ppo, ppo_eh; tuned configs x 10 seeds, paper configs x 3 seeds
seeds: 10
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
