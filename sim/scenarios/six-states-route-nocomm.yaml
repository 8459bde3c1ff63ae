# 6 MAVs, states sharing, no predator, without communication: the swarm flies a square route
# with 90 degree turns at 2 m/s. No MAV may read an escape (issue: no false escapes); the
# escape test, and the range of states sharing, are those of the states-sharing tables 5.2 and 5.4.
name: six-states-route-nocomm
description: 6 MAVs, states sharing, no predator, a square route with 90 degree turns at
  2 m/s, without communication (no escape may be read)
duration: 60.0
seed: 0
params: gazebo-6-states
communication: false
sensing: states
states_range: 20.0
swarm:
  count: 6
  formation: grid
  spacing: 5.0
  centre: [0.0, 0.0, 5.0]
route:
  points: [[0.0, 0.0, 5.0], [30.0, 0.0, 5.0], [30.0, 30.0, 5.0], [0.0, 30.0, 5.0], [0.0, 0.0, 5.0]]
  speed: 2.0
  gain: 1.0
  start_time: 5.0
params_override:
  escape:
    passive_trigger: change
    change: {predict: {}, drift: 0.2, threshold: 0.01}
    alarm: {}
