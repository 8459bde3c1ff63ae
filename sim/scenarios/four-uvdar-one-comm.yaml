# 4 MAVs, UVDAR, one sees the predator by its UVDAR code, with communication (thesis Table 5.7)
name: four-uvdar-one-comm
description: 4 MAVs, UVDAR, one sees the predator by its
  UVDAR code, with communication (thesis Table 5.7)
table: '5.7'
duration: 40.0
seed: 0
params: gazebo-4-uvdar
communication: true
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
# Beyond the thesis: the braking term (controller.params.BrakingParams). With UVDAR in the loop,
# MAV pairs localised to 0.1-0.3 m closed at 3-4 m/s and met: the thesis' Separation (2.10)-(2.13)
# decelerates by at most 0.7 m/s^2 from 5 m to 2 m (benchmarks/discussion.md).
# It reads closing speeds from neighbours' velocities, so these are Kalman-filtered
# (controller.tracking) under --sensing model too: finite differences of UVDAR positions (3.5)
# at 10 Hz are noise of metres per second that the term would brake on (render sensing filters
# its own). `params_override: {braking: null}` and `tracking: none` fly the thesis' controller.
tracking: kalman
# Beyond the thesis: the lateral escape (controller.params.LateralParams): an Active MAV leaves
# the predator's path, at Weihs and Webb's angle ahead of a faster predator, instead of fleeing
# along it as (4.1) does (benchmarks/bench_evasion.py). `escape: {lateral: null}` is (4.1).
# It keeps the side of the predator's line it has taken (LateralParams.commit_margin): the MAV that
# sees the predator starts near its line, and choosing the side afresh at every step it swung from
# one side to the other with its neighbours' mean offset and fled along the line (render sensing,
# 2.96 m closest in 20 runs, 4.13 m with the side kept). `lateral: {commit_margin: null}` chooses
# it afresh.
# Beyond the thesis: the MAV that sees the predator turns Active when the predator is within
# d_E1 of a neighbour it localises, not only of itself (EscapeParams.guard), and so reports it to
# the others while it is still about d_E1 from them: here it is the corner farthest from the
# predator, which by (4.4.1) alone turns Active when the predator is about 5 m from the others.
# `escape: {guard: null}` is (4.4.1).
# Beyond the thesis: the Escape force at least 1 m/s^2 within d_E2 (EscapeParams.min_gain): (4.2)
# falls to zero towards d_E2, and the MAVs Active by the guard or by its message, 8-15 m from the
# predator, would barely move. `escape: {min_gain: null}` is (4.2).
params_override:
  braking: {}
  escape:
    lateral: {commit_margin: 1.0}
    guard: 10.0
    min_gain: 1.0
# Beyond the thesis: a third UV fisheye facing back (uvdar.camera.named_rig). The two side
# fisheyes leave a 13 deg wedge ahead and behind where neither images a MAV: a head-on pass
# inside it met at 0.6 m in render sensing (A.1 seed 5; benchmarks/discussion.md).
# `uvdar_rig: left-right` is the thesis' rig.
uvdar_rig: left-right-back
