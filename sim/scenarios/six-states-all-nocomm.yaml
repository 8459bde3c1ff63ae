# 6 MAVs, states sharing, all see the predator, without communication (thesis Table 5.2)
name: six-states-all-nocomm
description: 6 MAVs, states sharing, all see the predator, without communication (thesis
  Table 5.2)
table: '5.2'
duration: 40.0
seed: 0
params: gazebo-6-states
communication: false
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
  seen_by: all
# Beyond the thesis: the change test (controller.params.ChangeParams) reads an escape from the
# neighbours' shared velocities. The thesis' velocity variance (4.8) compares two consecutive
# velocities and reads a smoothly accelerating neighbour late or never (t_r 2.3 s in 5.2, none
# in 5.4, benchmarks/discussion.md). `passive_trigger: velocity` flies the thesis' test.
params_override:
  escape:
    passive_trigger: change
    change: {}
