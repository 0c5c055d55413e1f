# Jumping with the extendable link (EWIP-Jump-v0): the paper's hold-move-hold to x = 2 m with a 4 cm
# step up across the path at x = 1 m. The LQR alone meets the step's face; the LQR with a scripted
# jump (crouch, full extension timed by the distance to the edge and the speed, tuck, LQR on landing)
# climbs it; so does policies/ppo_jump (PPO warm-started by behaviour cloning of that scripted jump);
# the linear MPC has no model of the step. Run: ewip eval --config eval/jump.yaml
trajectory: paper
physics_dt: 0.001
terrain: {height: 0.04, edge_x: 1.0}
controllers:
  - {name: LQR + jump, kind: jump}
  - {name: PPO (BC warm start), kind: policy, path: policies/ppo_jump}
  - {name: LQR, kind: lqr}
  - {name: MPC (preview), kind: mpc}
video: {enabled: true, fps: 30, width: 640, height: 480, workers: 2}
heatmaps: {enabled: false}
