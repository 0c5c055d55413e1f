# The two-wheeled robot (issue 34): every controller on the command suite and a figure-eight lap
# (ewip eval --config eval/two_wheel.yaml; docs/two_wheel.md). Metrics per controller and run: the RMS errors
# of v, omega and h, the cross-track error on the path, the energy, falls and the act time; figures of the
# commanded against the achieved v, omega, h and the x-y path from above; a chase-camera MP4 of each lap.
robot: ewip2
engine: pybullet          # or mujoco: the same URDF in MuJoCo
physics_dt: 0.001
controllers:
  - {name: LQR, kind: lqr}
  - {name: MPC, kind: mpc}
  - {name: PPO-EH, kind: policy, options: {path: policies/ppo_velocity_eh}}   # one PPO seed (docs/two_wheel.md)
suite: [hold, steps, ramps, turn_in_place, s_curve, height, combined]   # command_suite()'s families, 8 s each
path: {shape: figure_eight, size: 1.0, points: 400, speed: 0.4, lookahead: 0.25, ramp_time: 1.0, laps: 1.0}
video: {enabled: true, fps: 30, width: 640, height: 480}
