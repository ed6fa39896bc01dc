# Default for -m: joblib (loky processes) on this machine. Each job sets torch threads to 1,
# so n_jobs = number of cores to use. Override: hydra.launcher.n_jobs=4
# batch_size 1: jobs leave the queue one at a time, in the sweep's order (longest first, see
# conf/sweep/grid.yaml); joblib's "auto" would group the quick jobs (skipped runs, the batched
# backend's seed > 0 jobs) into batches that can hold a long one behind them.
defaults:
  - joblib
n_jobs: 2
batch_size: 1
