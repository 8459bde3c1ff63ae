# 6 MAVs, Boids alone (no escape), states sharing; the predator hunts the nearest member (thesis Table 5.10)
name: boids-states-hit
description: 6 MAVs, Boids alone (no escape), states sharing; the predator hunts the
  nearest member (thesis Table 5.10)
table: '5.10'
duration: 40.0
seed: 0
params: boids-states
sensing: states
obstacle_sensing: ideal
swarm:
  count: 6
  formation: grid
  spacing: 5.0
  centre:
  - 0.0
  - 0.0
  - 5.0
predator:
  start:
  - 45.0
  - 2.0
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
