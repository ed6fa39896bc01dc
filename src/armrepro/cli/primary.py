"""Top-level defaults of the primary config ``conf/config.yaml`` (read as YAML, nothing composed).

The commands that name a run without composing a training config (``export``, ``replay``, the
stages without a params.yaml) take their defaults from here, so they agree with a bare
``python -m armrepro``. Light: yaml only.
"""

from __future__ import annotations

import functools
import importlib.resources
from typing import Any

import yaml

from armrepro.config import CONFIG_MODULE, CONFIG_NAME


@functools.cache
def _primary() -> dict[str, Any]:
    text = importlib.resources.files(CONFIG_MODULE).joinpath(f"{CONFIG_NAME}.yaml").read_text()
    return yaml.safe_load(text) or {}


def primary_default(key: str) -> Any:
    """The value of top-level ``key`` in ``conf/config.yaml`` (KeyError if it is not set there)."""
    return _primary()[key]


def default_backend() -> str:
    """The training backend of a bare ``python -m armrepro`` (``backend`` in ``conf/config.yaml``)."""
    return str(primary_default("backend"))


__all__ = ["default_backend", "primary_default"]
