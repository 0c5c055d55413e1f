# The tracking protocol: PPO-EH and DDPG-EH on the reference family with domain randomization
# (train/configs/ppo_eh_tracking_v2.yaml, ddpg_eh_tracking.yaml), 3 seeds each, fixed budgets
# (PPO 12 M env steps, DDPG 0.5 M; ~12 min each), on the analytic backend; evaluated in PyBullet on held-out
# references, the paper trajectory and the robustness scenarios (docs/training.md).
#   ewip study train/studies/tracking_protocol.yaml --out runs/tracking_protocol --max-concurrent 1
name: tracking_protocol
description: ppo_eh_tracking, ddpg_eh_tracking; reference family + domain randomization, 3 seeds
seeds: 3
variants:
  ppo_eh_tracking:
    config: ../configs/ppo_eh_tracking_v2.yaml
  ddpg_eh_tracking:
    config: ../configs/ddpg_eh_tracking.yaml
