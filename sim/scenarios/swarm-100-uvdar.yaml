# 100 MAVs in formation on UVDAR (the fitted sensor model), a predator flying into the swarm; without communication
name: swarm-100-uvdar
description: 100 MAVs in formation, UVDAR sensor model, a predator flying into the swarm,
  without communication (beyond the thesis; parameters found by sim tune)
duration: 40.0
seed: 0
params: swarm-uvdar-level
communication: false
# the fitted UVDAR sensor model (sim.sensing_model); render sensing of 100 MAVs runs at a
# fraction of real time (BENCHMARKS.md)
sensing: model
# neighbours' velocities Kalman-filtered (controller.tracking): the braking term reads
# closing speeds from them
tracking: kalman
# four fisheyes (left, right, back and front; beyond the real rigs): the simulated MAVs do not
# yaw towards their motion, and with three a MAV fleeing backwards from a predator that chases
# it keeps the rig's forward blind wedge (a few degrees) towards it until it is within ~3 m
uvdar_rig: left-right-back-front
obstacle_sensing: ideal
swarm:
  count: 100
  formation: grid
  spacing: 4.0
  centre: [0.0, 0.0, 10.0]
  # one layer, flown level (the swarm-uvdar-level preset's LevelParams): the UV fisheyes image
  # nothing more than ~50 deg above or below the horizon, so a MAV straight above another is
  # invisible to it (the thesis' UVDAR swarms fly level too)
  layers: 1
  formation_yaw: 22.5
predator:
  start: [60.0, 0.0, 10.0]
  start_time: 2.0
  behaviour:
    centre:
      speed: 3.0
  seen_by: all
