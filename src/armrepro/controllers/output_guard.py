"""Where export and replay may write: never over a file without ``--force``, never through a symlink.

A received ``outputs/`` tree can hold a symlink where a tool's output directory belongs (a replay
directory linked to another folder): writing there would overwrite files outside the tree. And an
existing output may be someone's file of the same name. :func:`check_outputs` refuses both before
anything is computed, with one line (:class:`OutputRefused`, exit status 1 in the command lines):

* a directory on the way to the outputs that is a symlink, from ``root`` (the outputs root of a
  default path; the output's own directory for a path the user named) down;
* an output file that is a symlink, or a directory, or (without ``force``) exists.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path


class OutputRefused(Exception):
    """An output that would overwrite a file or be written through a symlink; the message is one line."""


def _chain(directory: Path, root: Path | None) -> list[Path]:
    """``directory`` and its ancestors down from ``root`` (``directory`` alone when ``root`` is None or not
    above it)."""
    directory = Path(os.path.abspath(directory))
    if root is None:
        return [directory]
    root = Path(os.path.abspath(root))
    if not directory.is_relative_to(root):
        return [directory]
    parts = directory.relative_to(root).parts
    return [root, *(root.joinpath(*parts[: i + 1]) for i in range(len(parts)))]


def check_outputs(files: Sequence[Path], force: bool, root: Path | None = None, what: str = "output") -> None:
    """Raise OutputRefused unless every file of ``files`` may be written (see the module docstring)."""
    for f in files:
        existing = Path(os.path.abspath(Path(f).parent))
        while not existing.exists() and not existing.is_symlink() and existing != existing.parent:
            existing = existing.parent  # the nearest ancestor that exists must be a directory
        if not existing.is_dir():
            raise OutputRefused(f"{existing} is not a directory: name another --out for the {what}")
        for d in _chain(Path(f).parent, root):
            if d.is_symlink():
                raise OutputRefused(f"{d} is a symlink (to {os.readlink(d)}): refusing to write the {what} "
                                    f"through it; remove the link or name another --out")
            if d.exists() and not d.is_dir():
                raise OutputRefused(f"{d} is a file, not a directory: name another --out for the {what}")
        f = Path(f)
        if f.is_symlink():
            raise OutputRefused(f"{f} is a symlink (to {os.readlink(f)}): refusing to write the {what} through it; "
                                f"remove the link or name another --out")
        if f.is_dir():
            raise OutputRefused(f"{f} is a directory: refusing to replace it with the {what}")
        if f.exists() and not force:
            raise OutputRefused(f"{f} exists: pass --force to replace it (the {what} is written anew)")


__all__ = ["OutputRefused", "check_outputs"]
