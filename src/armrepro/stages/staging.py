"""A stage's outputs replaced whole or not at all: written beside them, swapped in only on success.

``with staged(out_dir) as (tmp,):`` gives ``<out_dir>.tmp-<pid>`` to write into. When the block
ends normally, the previous ``out_dir`` is moved to ``<out_dir>.old-<pid>``, the new one renamed
into place and the old one removed; when it raises (or the stage exits), the temporary path is
removed and the previous outputs are untouched. Several outputs (a file and a directory) are
swapped one after another after all of them are written. Leftovers of a killed stage (its
``.tmp-<pid>`` / ``.old-<pid>``, pid no longer running) are cleared, or restored, on the next run.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

TMP_TAG = ".tmp-"
OLD_TAG = ".old-"


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return False  # ours from an earlier block of this process: stale too
    from armrepro.runs.lock import pid_alive

    return pid_alive(pid)


def clear_leftovers(final: Path) -> None:
    """Remove the ``.tmp-<pid>`` siblings of ``final`` left by dead processes; restore an ``.old-<pid>``
    sibling when ``final`` itself is gone (a kill between the two renames), else remove it."""
    if not final.parent.is_dir():
        return
    for sib in sorted(final.parent.iterdir()):
        for tag in (TMP_TAG, OLD_TAG):
            head = final.name + tag
            pid = sib.name[len(head):].split(".", 1)[0]  # <pid>, or <pid>.tmp of a file written inside
            if not sib.name.startswith(head) or not pid.isdigit() or _alive(int(pid)):
                continue
            if tag == OLD_TAG and sib.name == head + pid and not (final.exists() or final.is_symlink()):
                os.replace(sib, final)
            else:
                _remove(sib)


def replace(tmp: Path, final: Path) -> None:
    """Put ``tmp`` (a file or directory) in the place of ``final`` (which may not exist)."""
    old = final.with_name(f"{final.name}{OLD_TAG}{os.getpid()}")
    _remove(old)
    had = final.exists() or final.is_symlink()
    if had:
        os.replace(final, old)
    os.replace(tmp, final)
    if had:
        _remove(old)


@contextmanager
def staged(*finals: Path) -> Iterator[tuple[Path, ...]]:
    """Temporary paths beside ``finals`` (not created yet) that replace them if the block succeeds."""
    finals = tuple(Path(f) for f in finals)
    tmps = tuple(f.with_name(f"{f.name}{TMP_TAG}{os.getpid()}") for f in finals)
    for f, t in zip(finals, tmps):
        f.parent.mkdir(parents=True, exist_ok=True)
        clear_leftovers(f)
        _remove(t)
    try:
        yield tmps
    except BaseException:
        for t in tmps:
            _remove(t)
        raise
    missing = [t for t in tmps if not (t.exists() or t.is_symlink())]
    if missing:
        for t in tmps:
            _remove(t)
        raise RuntimeError(f"the stage wrote none of {[m.as_posix() for m in missing]}")
    for f, t in zip(finals, tmps):
        replace(t, f)


__all__ = ["OLD_TAG", "TMP_TAG", "clear_leftovers", "replace", "staged"]
