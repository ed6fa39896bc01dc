"""One training run: training, evaluation, checkpoints, logs and their on-disk layout."""
