# swarm-100-uvdar in 3D with three fisheyes, as the tunes of the swarm-uvdar and
# swarm-uvdar-level presets flew it (examples/tune-swarm-uvdar*.yaml)
name: swarm-100-uvdar-3d
description: 100 MAVs in formation, UVDAR sensor model, a predator flying into the swarm,
  without communication (beyond the thesis; parameters found by sim tune)
duration: 40.0
seed: 0
params: swarm-uvdar
communication: false
# the fitted UVDAR sensor model (sim.sensing_model); render sensing of 100 MAVs runs at a
# fraction of real time (BENCHMARKS.md)
sensing: model
# neighbours' velocities Kalman-filtered (controller.tracking): the braking term reads
# closing speeds from them
tracking: kalman
uvdar_rig: left-right-back
obstacle_sensing: ideal
swarm:
  count: 100
  formation: grid
  spacing: 4.0
  centre: [0.0, 0.0, 10.0]
  # one layer: the UV fisheyes image nothing more than ~50 deg above or below the horizon, so a
  # MAV straight above another is invisible to it (the thesis' UVDAR swarms fly level too)
  layers: 1
  formation_yaw: 22.5
predator:
  start: [60.0, 0.0, 10.0]
  start_time: 2.0
  behaviour:
    centre:
      speed: 3.0
  seen_by: all
