# The model-based baselines that the RL statistics are compared with (ewip stats --evaluate-config):
# the paper's MPC, the same MPC with the reference preview, and the LQR. Each is evaluated with the
# protocol's plan (starts, held-out references, scenarios) exactly as the trained policies are.
trajectory: paper
physics_dt: 0.001
controllers:
  - {name: MPC (paper), kind: mpc, options: {preview: false}}
  - {name: MPC (preview), kind: mpc}
  - {name: LQR, kind: lqr}
