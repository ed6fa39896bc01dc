# Default for -m: joblib (loky processes) on this machine. Each job sets torch threads to 1,
# so n_jobs = number of cores to use. Override: hydra.launcher.n_jobs=4
defaults:
  - joblib
n_jobs: 2
