"""``out_root`` checked on the filesystem before a run or sweep writes into it: it must be (or become) a directory."""

from __future__ import annotations

import os
from pathlib import Path

from armrepro.config import ConfigError


def check_out_root(out_root: str) -> None:
    """Raise ConfigError if ``out_root``, or the nearest of its ancestors that exists, is not a directory."""
    p = Path(os.path.abspath(out_root))
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    if not p.is_dir():
        what = "is a file" if p.is_file() else "is not a directory"
        where = "" if p == Path(os.path.abspath(out_root)) else f" (on the way to {out_root})"
        raise ConfigError(f"config key 'out_root' must be a directory path, but {p} {what}{where}, got {out_root!r}")


__all__ = ["check_out_root"]
