"""One training run: training, evaluation, checkpoints, logs and their on-disk layout."""

from armrepro.runs.controller import load_controller, load_run_config

__all__ = ["load_controller", "load_run_config"]
