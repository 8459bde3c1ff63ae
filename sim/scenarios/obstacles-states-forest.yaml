# 6 MAVs, states sharing, escaping through a forest (section 5.5, Table B.6)
name: obstacles-states-forest
description: 6 MAVs, states sharing, escaping through a forest (section 5.5, Table
  B.6)
table: B.6
duration: 40.0
seed: 0
params: obstacles-6-states
sensing: states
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
world:
  type: forest
  seed: 3
  density: 0.02
# Beyond the thesis: the lateral escape (controller.params.LateralParams): an Active MAV leaves
# the predator's path, at Weihs and Webb's angle ahead of a faster predator, instead of fleeing
# along it as (4.1) does (benchmarks/bench_evasion.py). `escape: {lateral: null}` is (4.1).
# And the braking term (controller.params.BrakingParams), with the obstacle force yielding to
# it: a MAV already moving away from an obstacle loses the part of the obstacle force towards
# a neighbour it closes on too fast. Without it one forest run in 50 brought two MAVs 0.66 m
# apart between the trees (benchmarks/bench_study.py). `braking: null` is the thesis' controller.
params_override:
  braking: {}
  escape:
    delta_min_speed: 0.2
    lateral: {}
