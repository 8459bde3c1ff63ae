# 1,000 MAVs in formation, states sharing, a predator flying into the swarm; without communication
name: swarm-1000-states
description: 1,000 MAVs in formation, states sharing, a predator flying into the swarm, without
  communication (beyond the thesis; parameters found by sim tune on 100 MAVs)
duration: 40.0
seed: 0
params: swarm-states
communication: false
sensing: states
obstacle_sensing: ideal
# the 32 nearest within range are candidates: the topological neighbourhood (k = 8) takes its
# neighbours from them, as it would from the default 128, at a quarter of the cost
max_neighbours: 32
swarm:
  count: 1000
  formation: grid
  spacing: 4.0
  centre: [0.0, 0.0, 20.0]
  layers: 4
predator:
  start: [90.0, 0.0, 20.0]
  start_time: 2.0
  behaviour:
    centre:
      speed: 3.0
  seen_by: all
  detection_range: 30.0
