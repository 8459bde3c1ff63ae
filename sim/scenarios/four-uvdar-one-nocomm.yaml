# 4 MAVs, UVDAR, one sees the predator by its UVDAR code, without communication (thesis Table 5.8)
name: four-uvdar-one-nocomm
description: 4 MAVs, UVDAR, one sees the predator by its
  UVDAR code, without communication (thesis Table 5.8)
table: '5.8'
duration: 40.0
seed: 0
params: gazebo-4-uvdar
communication: false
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
# Beyond the thesis: the fountain (controller.params.FountainParams) and the guard
# (EscapeParams.guard). The one MAV that sees the predator is the corner farthest from it, and
# without a message the others only read that it escapes: with (4.1) and the thesis' Passive
# mode they follow it down the predator's path and are run down (closest approach 1.7 m mean in
# Tables 5.8 and A.2, 0.7 m the closest run). Here the MAV that sees the predator turns Active as soon as the
# predator is within 10 m of a neighbour (the guard), and flies across the line from the
# predator to its group; the others read that line from its startle (against their own
# velocity low-passed over 3 s, the flock's drift: FountainParams.against) and part round it,
# 4.8 m off on either side, r_B-linked, until it no longer shows the active-mode code
# (benchmarks/bench_evasion.py). `escape: {fountain: null, guard: null}` is the thesis' escape.
params_override:
  braking: {}
  escape:
    guard: 10.0
    fountain: {}
# Beyond the thesis: a third UV fisheye facing back (uvdar.camera.named_rig). The two side
# fisheyes leave a 13 deg wedge ahead and behind where neither images a MAV: a head-on pass
# inside it met at 0.6 m in render sensing (A.1 seed 5; benchmarks/discussion.md).
# `uvdar_rig: left-right` is the thesis' rig.
uvdar_rig: left-right-back
