# 4 MAVs, UVDAR, one sees the predator by its UVDAR code, without communication (thesis Table 5.8)
name: four-uvdar-one-nocomm
description: 4 MAVs, UVDAR, one sees the predator by its
  UVDAR code, without communication (thesis Table 5.8)
table: '5.8'
duration: 40.0
seed: 0
params: gazebo-4-uvdar
communication: false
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
  seen_by: one
