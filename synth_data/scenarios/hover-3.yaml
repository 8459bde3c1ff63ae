# One observer with the default rig (UV fisheye cameras facing left and right)
# hovering at 3 m; three MAVs move between 2 and 15 m from it for 10 s.
name: hover-3
description: Observer hovering; three quadrotors at 2-15 m, one switching to the active-mode code
duration: 10.0
fps: 60.0
seed: 0
codes: manchester
layout: quadrotor
observer:
  static: {position: [0.0, 0.0, 3.0], yaw: 0.0}
targets:
  - target: 0  # circles on the left 1 m above the observer, 2 to 8 m away, yawing slowly
    trajectory:
      circle: {centre: [0.0, 5.0, 4.0], radius: 3.0, period: 10.0, phase: -1.5708, yaw_rate: 0.3}
  - target: 1  # swings out on the right from 3 m to 11 m and back to 15 m, climbing
    trajectory:
      waypoints: {points: [[0.0, 1.5, -2.6, 3.2], [5.0, -6.0, -9.0, 5.0], [10.0, 4.0, -14.0, 3.5]],
                  yaw: 0.5}
  - target: 2  # climbs on the left-front from 9 m to 12 m; shows the active-mode code from 6 s
    active_from: 6.0
    trajectory:
      linear: {start: [5.0, 7.5, 1.5], velocity: [0.25, 0.2, 0.15], yaw: -0.4}
