# 100 MAVs in formation, states sharing, a predator flying into the swarm; without communication
name: swarm-100-states
description: 100 MAVs in formation, states sharing, a predator flying into the swarm, without
  communication (beyond the thesis; parameters found by sim tune)
duration: 40.0
seed: 0
params: swarm-states
communication: false
sensing: states
obstacle_sensing: ideal
swarm:
  count: 100
  formation: grid
  spacing: 4.0
  centre: [0.0, 0.0, 10.0]
  layers: 2
predator:
  start: [60.0, 0.0, 10.0]
  start_time: 2.0
  behaviour:
    centre:
      speed: 3.0
  seen_by: all
  # each MAV sees it within 30 m; the others read the escape from their neighbours' motion
  detection_range: 30.0
