# 6 MAVs, states sharing, one sees the predator, without communication (thesis Table 5.4)
name: six-states-one-nocomm
description: 6 MAVs, states sharing, one sees the predator, without communication
  (thesis Table 5.4)
table: '5.4'
duration: 40.0
seed: 0
params: gazebo-6-states
communication: false
sensing: states
states_range: 20.0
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
  seen_by: one
  # the MAV the predator reaches first (the grid's corner towards +x): in the thesis the one MAV
  # that sees it detects it 0.03-0.12 s after the predator first comes within d_E1 of any MAV
  seer: 5
# Beyond the thesis: the lateral escape (controller.params.LateralParams): an Active MAV leaves
# the predator's path, at Weihs and Webb's angle ahead of a faster predator, instead of fleeing
# along it as (4.1) does (benchmarks/bench_evasion.py). `escape: {lateral: null}` is (4.1).
# The escape is read by the change test (controller.params.ChangeParams) on what is left of a
# neighbour's motion once its Boids forces are predicted (`predict`): (4.8) compares two
# consecutive velocities and reads a smooth escape late or never (Table 5.2 in 2.2 s, 5.4 never;
# BENCHMARKS.md). The prediction needs the neighbours' neighbours, so the MAVs receive the
# states of those within `states_range` (2.5 r_B; the default is 1.2 r_B); `change: {predict:
# null}` is the test on the recent mean of the relative acceleration. A Passive MAV flees from
# the predator it infers from the neighbours that showed the escape
# (controller.params.AlarmParams): in the thesis' Passive mode the MAVs that read the escape of
# 5.4 follow the Active one into the predator's path and are run down in most runs.
# `escape: {passive_trigger: velocity, change: null, alarm: null}` reads (4.8) with its hover
# gate and flies the thesis' Passive mode.
params_override:
  escape:
    delta_min_speed: 0.2
    lateral: {}
    passive_trigger: change
    change: {predict: {}, drift: 0.2, threshold: 0.01}
    alarm: {}
