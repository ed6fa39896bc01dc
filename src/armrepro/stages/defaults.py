"""Stage option defaults from ``params.yaml``: the single place the pipeline's settings are typed.

A stage's command in ``dvc.yaml`` passes top-level keys and whole sections of ``params.yaml`` as
``--key value`` flags; :func:`stage_parser` reads the same keys from the ``params.yaml`` of the
working directory (or ``--params PATH``) and makes them the defaults of those options. Without
the file the options are required.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

PARAMS_FILE = Path("params.yaml")


def params_path(argv: Sequence[str] | None) -> Path:
    """The ``--params`` file named in ``argv`` (default ``params.yaml`` in the working directory)."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--params", type=Path, default=PARAMS_FILE)
    return pre.parse_known_args(argv)[0].params


def load_defaults(path: Path, sources: Sequence[str]) -> dict[str, Any]:
    """Option defaults from ``path``: each source is a top-level key or a section whose keys are options."""
    if not path.is_file():
        return {}
    params = yaml.safe_load(path.read_text()) or {}
    out: dict[str, Any] = {}
    for src in sources:
        value = params.get(src)
        if isinstance(value, dict):
            out.update(value)
        elif value is not None:
            out[src] = value
    return out


class StageParser(argparse.ArgumentParser):
    """Argument parser of a stage: option defaults from ``params.yaml``, shown by ``--help``."""

    def __init__(self, prog: str, description: str, sources: Sequence[str],
                 argv: Sequence[str] | None = None) -> None:
        super().__init__(prog=prog, description=description,
                         formatter_class=argparse.ArgumentDefaultsHelpFormatter)
        path = params_path(argv)
        self.param_defaults = load_defaults(path, sources)
        self._top = (yaml.safe_load(path.read_text()) or {}) if path.is_file() else {}
        where = f"{path}: {', '.join(sources)}" if self.param_defaults else f"{path} not found: options required"
        self.add_argument("--params", type=Path, default=PARAMS_FILE,
                          help=f"file whose values are the defaults below ({where})")

    def top_level(self, key: str) -> Any:
        """A top-level value of the params file (None if absent), e.g. ``backend``."""
        value = self._top.get(key)
        return None if isinstance(value, dict) else value

    def add_param(self, flag: str, **kwargs: Any) -> argparse.Action:
        """Add ``--key``; its default is ``key`` of params.yaml, else it is required (flags default off)."""
        key = flag.lstrip("-")
        if key in self.param_defaults:
            kwargs["default"] = self.param_defaults[key]
        elif kwargs.get("action") != "store_true":
            kwargs.update(required=True, default=argparse.SUPPRESS)  # no "(default: None)" in --help
        return self.add_argument(flag, **kwargs)
