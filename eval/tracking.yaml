# The tracking protocol's shipped policies beside the model-based controllers, on the paper trajectory
# (ewip eval --config eval/tracking.yaml). Their statistics over seeds, held-out references and the
# robustness scenarios are docs/data/rl_statistics.csv and docs/data/tracking_targets.csv
# (ewip stats; docs/evaluation.md).
trajectory: paper
physics_dt: 0.001
controllers:
  - {name: MPC (preview), kind: mpc}
  - {name: LQR, kind: lqr}
  - {name: PPO-EH tracking, kind: policy, path: policies/ppo_eh_tracking}
  - {name: DDPG-EH tracking, kind: policy, path: policies/ddpg_eh_tracking}
  - {name: SAC-EH tracking, kind: policy, path: policies/sac_eh_tracking}   # the tracking ablation's SAC with a 3x action-rate weight (sac_rate: its median seed)
video: {enabled: true, fps: 30, width: 640, height: 480, workers: 2}
heatmaps: {enabled: false}
robustness:
  seeds: 4
  scenarios: [push, noise, bob_mass-20%, bob_mass+20%, friction-30%, friction+30%]
  push_impulse: 0.04
  push_time: 5.0
