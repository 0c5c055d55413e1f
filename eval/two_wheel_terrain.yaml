# The two-wheeled robot on terrain (issue 35, item 5): every controller on each terrain over held-out commands
# and several seeds (a fresh rough ground per seed), in PyBullet at 1 kHz; success, the v and yaw-rate errors,
# the body's roll, energy and falls as IQM / means with 95 % bootstrap CIs; a chase-camera video per terrain.
#   ewip eval --config eval/two_wheel_terrain.yaml        # -> results/two_wheel_terrain (docs/terrain.md)
# The terrains are the issue's: slopes up and down and side slopes of 10 deg, rough ground of +-2 cm and a 4 cm
# step. The controllers: the LQR, the LQR with the slope estimated from the IMU (IMUSlopeCompensation) and the
# MPC with it; on the step both IMU controllers also jump (the scripted jump, the edge told; it climbs 4 cm
# from 0.6 m/s, not from 0.3: docs/data/terrain_limits.csv).
robot: ewip2
controllers:
  - {name: LQR, kind: lqr}
  - {name: LQR+IMU, kind: lqr, slope: imu, jump: true}
  - {name: MPC+IMU, kind: mpc, slope: imu, jump: true}
  - {name: PPO-EH, kind: policy, options: {path: policies/ppo_velocity_eh}}   # one PPO seed, trained on flat ground
terrains:
  - {name: flat, kind: flat}
  - {name: slope up 10, kind: slope, angle_deg: 10}
  - {name: slope down 10, kind: slope, angle_deg: -10}
  - {name: side slope 10, kind: side_slope, angle_deg: 10}
  - {name: rough 2 cm, kind: rough, amplitude: 0.02, wavelength: 0.3}
  - {name: step 4 cm, kind: step, height: 0.04, distance: 0.8}
commands: {duration: 8.0, v_max: 0.4, omega_max: 0.8, h_span: 0.04, seed_base: 30000, step_speed: 0.6,
           step_duration: 6.0}
success: {rms_v: 0.15, rms_omega: 0.3}
seeds: 8
video_controller: LQR+IMU
video: {enabled: true, fps: 30, width: 640, height: 480}
