# 4 MAVs, Boids alone (no escape), UVDAR; the predator hunts the nearest member (thesis Table 5.12)
name: boids-uvdar-hit
description: 4 MAVs, Boids alone (no escape), UVDAR; the
  predator hunts the nearest member (thesis Table 5.12)
table: '5.12'
duration: 40.0
seed: 0
params: boids-uvdar
sensing: render  # the UVDAR pipeline in the loop; --sensing model for the fitted sensor
obstacle_sensing: ideal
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
    hunt:
      speed: 5.0
      law: pursuit
      lead: 0.3
  limits:
    v_max: 6.0
    a_max: 4.0
    radius: 0.5
