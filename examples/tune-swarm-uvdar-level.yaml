# CMA-ES over the swarm controller on 100 MAVs with the UVDAR sensor model and level flight
# (three fisheyes), from the swarm-uvdar values, four seeds per candidate:
# `uvdar-escape sim tune examples/tune-swarm-uvdar-level.yaml --out tune-uvdar-level`
scenarios: [swarm-100-uvdar-3d.yaml]
seeds: {start: 1100, count: 4}
parameters:                       # [low, high, start]
  params_override.level.k_z: [0.3, 3.0, 1.0]
  params_override.level.c_z: [0.5, 4.0, 2.0]
  params_override.neighbourhood.k: [3, 10, 4]
  params_override.normal.separation.k_2s: [0.5, 8.0, 4.9167]
  params_override.passive.separation.k_2s: [0.5, 8.0, 3.0122]
  params_override.passive.cohesion.k_1c: [0.02, 0.4, 0.1584]
  params_override.following.k_f: [0.02, 1.0, 0.3401]
  params_override.braking.gain: [0.1, 4.0, 0.2782]
  params_override.braking.r_0: [0.5, 3.0, 0.6332]
  params_override.braking.a: [0.3, 3.0, 2.0014]
integers: [params_override.neighbourhood.k]
generations: 10
population: 10
sigma: 0.2
seed: 0
pair_target: 1.5
