"""Small file-level helpers shared by both training backends: atomic writes and run bookkeeping."""

from __future__ import annotations

import json
import os
import resource
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from armrepro.runs import layout


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temp file and a rename (never a half-written file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_done(run_dir: Path) -> dict[str, Any] | None:
    """The JSON of the done.json in ``run_dir``, or None if it is absent or unreadable: an extension's record
    (``armrepro.runs.extension``). A training run's record: ``armrepro.runs.done_record.read_done``."""
    try:
        return json.loads((run_dir / layout.DONE_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None


CHECKPOINT_COMPLETE = "COMPLETE"  # marker file of a finished checkpoint; holds the run's config hash


def checkpoint_dir(run_dir: Path, step: int) -> Path:
    """Directory of the checkpoint at env step ``step``: ``checkpoints/step_<9 digits>``."""
    return run_dir / layout.CHECKPOINT_DIR / f"step_{int(step):09d}"


def complete_checkpoints(run_dir: Path, chash: str) -> dict[int, Path]:
    """{step: directory} of the finished checkpoints written with config hash ``chash``."""
    root = run_dir / layout.CHECKPOINT_DIR
    out: dict[int, Path] = {}
    if root.is_dir():
        for d in root.glob("step_*"):
            try:
                if (d / CHECKPOINT_COMPLETE).read_text().strip() == chash:
                    out[int(d.name.split("_")[1])] = d
            except (OSError, ValueError):
                continue
    return out


def write_checkpoint(run_dir: Path, step: int, chash: str, write: Callable[[Path], None]) -> Path:
    """Write a checkpoint atomically: ``write(tmp_dir)``, the marker, then one rename; returns its dir."""
    final = checkpoint_dir(run_dir, step)
    final.parent.mkdir(exist_ok=True)
    return _write_marked(final, chash, write)


def _write_marked(final: Path, chash: str, write: Callable[[Path], None]) -> Path:
    """``write(tmp_dir)``, the completion marker holding ``chash``, then one rename onto ``final``."""
    tmp = final.with_name(final.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    write(tmp)
    (tmp / CHECKPOINT_COMPLETE).write_text(chash)
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return final


def write_final_state(run_dir: Path, chash: str, write: Callable[[Path], None]) -> Path:
    """Write a finished run's end-of-training state atomically into ``final_state/`` (marker, one rename)."""
    return _write_marked(run_dir / layout.FINAL_STATE_DIR, chash, write)


def prune_checkpoints(run_dir: Path, keep: Path) -> None:
    """Remove every checkpoint directory of the run but ``keep``."""
    for old in (run_dir / layout.CHECKPOINT_DIR).glob("step_*"):
        if old != keep:
            shutil.rmtree(old, ignore_errors=True)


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
