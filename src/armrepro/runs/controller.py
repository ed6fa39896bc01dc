"""Load what a finished run left behind: its config and its trained controller."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from armrepro.config import Config
from armrepro.storage.model_zip import ControllerLoadError  # re-exported for callers
from armrepro.runs import layout


def load_run_config(run_dir: str | Path) -> Config:
    """The validated :class:`Config` a run was trained with (from its ``config.yaml``).

    ``armrepro.runs.config_file.RunConfigError`` (a ValueError) names the file when it is not a run
    config (damaged, cut, a YAML tag, keys of another schema); ``ConfigError`` when a value is refused.
    """
    path = Path(run_dir) / layout.CONFIG_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: {run_dir} is not a (started) training run")
    from armrepro.runs.config_file import read_run_config

    return read_run_config(path)


def load_controller(run_dir: str | Path) -> Any:
    """The trained SB3 model of a finished run; use ``predict(obs, deterministic=True)``.

    Safe on a shared run directory: the model is built from the run's ``config.yaml`` (as training
    builds it) and only the weights are read from ``model.zip`` (``torch.load(weights_only=True)``);
    nothing is unpickled. A ``model.zip`` that holds anything but plain weights, or weights that do
    not fit the config, raises :class:`ControllerLoadError` naming the file.
    """
    from armrepro.rl.build import load_model, make_vec_env

    run_dir = Path(run_dir)
    model_path = run_dir / layout.MODEL_FILE
    if not model_path.exists():
        raise FileNotFoundError(f"{model_path} not found: the run has not finished (no final model)")
    cfg = load_run_config(run_dir)
    return load_model(model_path, make_vec_env(cfg), cfg)


__all__ = ["ControllerLoadError", "load_controller", "load_run_config"]

