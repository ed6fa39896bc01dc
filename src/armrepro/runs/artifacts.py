"""Small file-level helpers shared by both training backends: atomic writes and run bookkeeping."""

from __future__ import annotations

import json
import os
import resource
from pathlib import Path
from typing import Any

from armrepro.runs import layout


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temp file and a rename (never a half-written file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_done(run_dir: Path) -> dict[str, Any] | None:
    """The run's done.json, or None if it is absent or unreadable."""
    try:
        return json.loads((run_dir / layout.DONE_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None


def cpu_seconds() -> float:
    """User + system CPU time of this process [s]."""
    t = os.times()
    return t.user + t.system


def peak_rss_mb() -> float:
    """Peak resident memory of this process [MB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def to_yaml(cfg: Any) -> str:
    """A dataclass config as YAML."""
    from omegaconf import OmegaConf

    return OmegaConf.to_yaml(OmegaConf.structured(cfg))
