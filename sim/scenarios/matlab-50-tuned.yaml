# matlab-50 (thesis section 5.1, Table B.1) with parameters tuned by sim tune (examples/tune-matlab-50.yaml): the topological neighbourhood and the braking term beyond the thesis; matlab-50 keeps the thesis' table
name: matlab-50-tuned
description: matlab-50 (thesis section 5.1) with tuned parameters (beyond the thesis;
  found by sim tune)
duration: 40.0
seed: 0
params: matlab-50-tuned
sensing: states
obstacle_sensing: ideal
gps_noise: 0.0
velocity_noise: 0.0
swarm:
  count: 50
  formation: grid
  spacing: 4.0
  centre:
  - 0.0
  - 0.0
  - 10.0
  layers: 2
  limits:
    v_max: 3.0
    a_max: 30.0
    j_max: 2000.0
    lag: 0.02
    k_p: 20.0
    k_d: 9.0
    radius: 0.25
predator:
  start:
  - 60.0
  - 0.0
  - 10.0
  start_time: 2.0
  behaviour:
    centre:
      speed: 3.0
world:
  type: forest
  seed: 5
  density: 0.006
params_override:
  escape:
    delta_min_speed: 0.2
rates:
  physics: 20.0
  control: 10.0
