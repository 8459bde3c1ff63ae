# A quadrotor flies behind a row of trees on the observer's left, in low sun:
# occlusion by obstacles, a sun glare and two glints on the ground.
name: forest-pass
description: One quadrotor passing behind trees at 6-9 m, with the sun and glints in view
duration: 8.0
fps: 60.0
seed: 1
observer:
  static: {position: [0.0, 0.0, 2.0], yaw: 0.0}
targets:
  - target: 0
    trajectory:
      linear: {start: [-8.0, 7.0, 2.2], velocity: [2.0, 0.0, 0.0], yaw: 0.0}
obstacles:
  cylinders:
    - [-4.0, 4.0, 0.25, 0.0, 8.0]
    - [-1.0, 4.2, 0.3, 0.0, 8.0]
    - [2.0, 3.8, 0.25, 0.0, 8.0]
    - [5.0, 4.1, 0.35, 0.0, 8.0]
distractors:
  sun: {azimuth: 110.0, elevation: 25.0}
  glints:
    - [4.0, 6.0, 0.05, 20000.0]
    - [-3.0, -5.0, 0.05, 20000.0]
