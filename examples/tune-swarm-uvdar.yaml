# CMA-ES over the swarm controller on 100 MAVs with the UVDAR sensor model (Boids in 3D, three
# fisheyes), two seeds per candidate: `uvdar-escape sim tune examples/tune-swarm-uvdar.yaml --out tune-uvdar`
scenarios: [swarm-100-uvdar-3d.yaml]
seeds: {start: 1000, count: 2}
parameters:                       # [low, high, start]
  params_override.neighbourhood.k: [4, 12, 7]
  params_override.normal.separation.k_2s: [0.5, 5.0, 1.45]
  params_override.passive.separation.k_2s: [0.5, 5.0, 1.95]
  params_override.passive.cohesion.k_1c: [0.02, 0.4, 0.2]
  params_override.following.k_f: [0.02, 1.0, 0.1]
  params_override.braking.gain: [0.2, 4.0, 1.0]
  params_override.braking.r_0: [0.5, 3.0, 1.0]
  params_override.braking.a: [0.3, 3.0, 1.0]
integers: [params_override.neighbourhood.k]
generations: 8
population: 8
sigma: 0.25
seed: 0
pair_target: 1.5
