"""Experiments on the simulator: `sweep` / `sweep_dask` (grids of runs, resumable),
`bench*` and `baseline` (`make bench` and its numpy baselines), `figures` (the paper's
figures), `demo` (`make demo`) and `sitl_ardusub` (a real ArduSub SITL harness)."""
