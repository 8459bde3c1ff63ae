# 4 MAVs, UVDAR (the fitted sensor model), no predator, without communication: the swarm flies
# a square route with 90 degree turns at 2 m/s. The active-mode LED code is switched off
# (passive_trigger: change), so the escape test reads the neighbours' noisy, Kalman-filtered
# UVDAR velocities alone; no MAV may read an escape.
name: four-uvdar-route-nocomm
description: 4 MAVs, UVDAR sensor model, no predator, a square route with 90 degree turns at
  2 m/s, without communication and without the active-mode LED code (no escape may be read)
duration: 60.0
seed: 0
params: gazebo-4-uvdar
communication: false
sensing: model
swarm:
  count: 4
  formation: grid
  spacing: 5.0
  centre: [0.0, 0.0, 5.0]
  formation_yaw: 22.5
route:
  points: [[0.0, 0.0, 5.0], [30.0, 0.0, 5.0], [30.0, 30.0, 5.0], [0.0, 30.0, 5.0], [0.0, 0.0, 5.0]]
  speed: 2.0
  gain: 1.0
  start_time: 5.0
tracking: kalman
uvdar_rig: left-right-back
params_override:
  braking: {}
  # the change test with a 1 s smoothing and a drift above the noise of UVDAR velocities
  # (docs/controller.md), without the LED code
  escape:
    passive_trigger: change
    change: {drift: 0.7, threshold: 0.5, memory: 0.5, smoothing: 1.0}
