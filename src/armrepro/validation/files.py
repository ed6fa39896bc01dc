"""Received files read only when they are regular files of a bounded size (issue 37, "bounded reads").

A file received with the runs may be a symlink to ``/dev/zero`` or a FIFO (a read never ends) or far
larger than anything training writes (a read exhausts memory). :func:`check_received` refuses both
before a byte is read, with one line naming the file.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

KIB, MIB, GIB = 1 << 10, 1 << 20, 1 << 30


class ReceivedFileError(ValueError):
    """A received file that is not a regular file, or larger than its kind can be; one line naming it."""


def _size_text(n: int) -> str:
    for unit, size in (("GiB", GIB), ("MiB", MIB), ("KiB", KIB)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} B"


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def check_received(path: Path | str, limit: int, what: str) -> int:
    """The size of ``path`` [bytes]; ReceivedFileError unless it is a regular file of at most ``limit`` bytes.

    ``what`` names the kind in the message (``"a done.json"``). A symlink is followed: to a regular file
    it is read like one, to a device it is refused. FileNotFoundError when it does not exist.
    """
    st = os.stat(path)  # follows a symlink: /dev/zero behind one is a character device
    if not stat.S_ISREG(st.st_mode):
        raise ReceivedFileError(f"{path}: {_kind(st.st_mode)}, not a regular file: refused ({what} is a file)")
    if st.st_size > limit:
        raise ReceivedFileError(f"{path}: {_size_text(st.st_size)}, more than the {_size_text(limit)} {what} can "
                                f"be: refused unread")
    return st.st_size


__all__ = ["GIB", "KIB", "MIB", "ReceivedFileError", "check_received"]
