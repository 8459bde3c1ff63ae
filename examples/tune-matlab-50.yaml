# CMA-ES over matlab-50's controller beyond the thesis (the topological neighbourhood and the
# braking term): `uvdar-escape sim tune examples/tune-matlab-50.yaml --out tune-matlab-50`.
# matlab-50 has no noise: every seed flies the same run, so one is enough.
scenarios: [matlab-50-tuned]
seeds: [0]
parameters:                       # [low, high, start]
  params_override.neighbourhood.k: [4, 12, 7]
  params_override.normal.separation.k_2s: [0.5, 5.0, 1.45]
  params_override.passive.separation.k_2s: [0.5, 5.0, 1.45]
  params_override.braking.gain: [0.2, 4.0, 1.0]
  params_override.braking.r_0: [0.5, 3.0, 1.0]
  params_override.braking.a: [0.3, 3.0, 1.0]
integers: [params_override.neighbourhood.k]
generations: 10
population: 8
sigma: 0.25
seed: 0
pair_target: 1.5
