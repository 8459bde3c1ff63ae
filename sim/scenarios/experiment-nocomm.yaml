# The real-world experiment of chapter 6: 3 MAVs with UVDAR, all see the predator by UVDAR, a pilot chases them for 254 s, without communication (Table C.2)
name: experiment-nocomm
description: 'The real-world experiment of chapter 6: 3 MAVs with UVDAR, all see the
  predator by UVDAR, a pilot chases them for 254 s, without communication (Table C.2)'
table: C.2
duration: 254.0
seed: 0
params: experiment-nocomm
communication: false
sensing: render  # the UVDAR pipeline in the loop; --sensing model for the fitted sensor
obstacle_sensing: ideal
swarm:
  count: 3
  formation: grid
  spacing: 5.0
  centre:
  - 0.0
  - 0.0
  - 5.0
  formation_yaw: 22.5
predator:
  start:
  - 35.0
  - 20.0
  - 5.0
  start_time: 5.0
  behaviour:
    chase:
      speed:
      - 1.5
      - 3.0
      chase_time:
      - 10.0
      - 30.0
      pause_time:
      - 3.0
      - 10.0
      keep_distance: 3.0
  seen_by: all
