# A sweep: every scenario x seed x grid point, on a local Dask cluster (sim.sweep).
scenarios: [six-states-all-nocomm]
seeds: {start: 0, count: 2}
grid: {comm.loss: [0.0, 0.2]}
