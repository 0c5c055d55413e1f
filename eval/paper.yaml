# The paper's comparison (ewip eval). Relative policy paths resolve against the current
# directory (run from the repository root), or against --policy-root / a policy_root: key
# (relative to this file) when given.
trajectory: paper          # hold 3 s, 2 m in 4 s, hold 3 s
physics_dt: 0.001
controllers:
  - {name: MPC (paper), kind: mpc, options: {preview: false}}   # as the paper ran it: no reference preview
  - {name: MPC (preview), kind: mpc}                            # the same MPC seeing the trajectory ahead
  - {name: LQR, kind: lqr}
  - {name: DDPG, kind: policy, path: policies/ddpg}
  - {name: DDPG-EH, kind: policy, path: policies/ddpg_eh}
  - {name: PPO, kind: policy, path: policies/ppo}
  - {name: PPO-EH, kind: policy, path: policies/ppo_eh}
video: {enabled: true, fps: 30, width: 640, height: 480, workers: 2}
# Figs. 10-11: DDPG-EH, the paper's "best RL controller", and PPO-EH, the best RL variant by the
# statistics over seeds (docs/evaluation.md), each beside the MPC as the paper ran it.
heatmaps: {enabled: true, controllers: [DDPG-EH, PPO-EH], grid: 15, theta_range: [-0.3, 0.3], x_range: [-0.3, 0.3],
           theta_dot_range: [-1.5, 1.5]}
robustness:
  seeds: 3
  scenarios: [push, noise, bob_mass-20%, bob_mass+20%, friction-30%, friction+30%]
  push_impulse: 0.04       # N·s on the bob, scaled by 0.5–1.0 per seed, random sign
  push_time: 5.0           # s, mid-move (omit for the middle of the trajectory)
