# 6 MAVs, Boids alone (no escape), states sharing; the predator flies to the centre (thesis Table 5.9)
name: boids-states-centre
description: 6 MAVs, Boids alone (no escape), states sharing; the predator flies to
  the centre (thesis Table 5.9)
table: '5.9'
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
    centre:
      speed: 3.0
  limits:
    v_max: 6.0
    a_max: 4.0
    radius: 0.5
