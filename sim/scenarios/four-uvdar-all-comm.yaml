# 4 MAVs, UVDAR, all see the predator by its UVDAR code, with communication (thesis Table 5.5)
name: four-uvdar-all-comm
description: 4 MAVs, UVDAR, all see the predator by its
  UVDAR code, with communication (thesis Table 5.5)
table: '5.5'
duration: 40.0
seed: 0
params: gazebo-4-uvdar
communication: true
sensing: render  # the UVDAR pipeline in the loop; --sensing model for the fitted sensor
swarm:
  count: 4
  formation: grid
  spacing: 5.0
  centre:
  - 0.0
  - 0.0
  - 5.0
  formation_yaw: 22.5
predator:
  start:
  - 39.0
  - 22.5
  - 5.0
  start_time: 2.0
  behaviour:
    centre:
      speed: 3.0
  seen_by: all
