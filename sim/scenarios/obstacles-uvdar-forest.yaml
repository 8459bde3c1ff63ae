# 4 MAVs, UVDAR, escaping through a forest (section 5.5, Table B.7)
name: obstacles-uvdar-forest
description: 4 MAVs, UVDAR, escaping through a forest (section
  5.5, Table B.7)
table: B.7
duration: 40.0
seed: 0
params: obstacles-4-uvdar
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
world:
  type: forest
  seed: 3
  density: 0.02
# Beyond the thesis, as in the six 4-MAV UVDAR scenarios (their files say why): the braking
# term with Kalman-filtered neighbour velocities, and a third fisheye facing back. With the
# thesis' controller and rig, render sensing lost 2 of 3 seeds of the house: a MAV escaping
# along the predator's line was pinned against the house, which the predator flies through.
# And an Active MAV within r_O of an obstacle slides along v + 0.5 s F_E, not its velocity
# (controller.params.ObstacleParams.slide_escape): the thesis' orthogonal force (2.22) slid the
# one MAV the house lost in 50 model seeds along the predator's path until it was caught.
tracking: kalman
# Beyond the thesis: the lateral escape (controller.params.LateralParams): an Active MAV leaves
# the predator's path, at Weihs and Webb's angle ahead of a faster predator, instead of fleeing
# along it as (4.1) does (benchmarks/bench_evasion.py). `escape: {lateral: null}` is (4.1).
# The braking term comes with the obstacle force yielding to it (BrakingParams.obstacle_yield):
# a MAV already moving away from an obstacle loses the part of the obstacle force towards a
# neighbour it closes on too fast. With `braking: {obstacle_yield: false}` a tree within r_O
# threw one MAV into another under render sensing in the forest (benchmarks/bench_study.py).
params_override:
  braking: {}
  escape:
    lateral: {}
  obstacle:
    slide_escape: 0.5
uvdar_rig: left-right-back
