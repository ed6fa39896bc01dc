"""A per-run lock: one process at a time trains (or decides to skip) a run directory.

:func:`acquire` takes an exclusive ``fcntl.flock`` on ``<run dir>/run.lock`` (``layout.LOCK_FILE``)
without waiting and writes who holds it into the file (pid, host, boot id, start time, UTC). A run
that another process holds raises :class:`RunLocked` naming that process. The kernel drops a flock
when its process dies (even ``kill -9``), so a lock file left behind is only a record: the next
process takes the run over and :attr:`RunLock.took_over` says whose lock it was and why it was stale
(the process is gone, the host rebooted, or it ended without removing the file).
:meth:`RunLock.release` removes the file, so a finished run directory holds no lock file.

Where ``flock`` is not supported (it raises ENOLCK / EOPNOTSUPP, e.g. NFS mounted ``nolock`` on some
kernels, or no ``fcntl`` at all) the record itself is the lock: created exclusively
(``O_CREAT | O_EXCL``) and taken over when its process is gone on this host or its host rebooted
(boot id ``/proc/sys/kernel/random/boot_id``); a record of another host is never taken over
(remove the file once that host's process is surely gone). NFS mounted ``nolock`` whose client
emulates flock locally gives each host its own locks: there two hosts can both train one run.

:func:`holder` tells a reader (a stage, publish) whether a run is being written, without taking
the lock for longer than a non-blocking shared flock on the existing file.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from armrepro.runs import layout

try:
    import fcntl
except ImportError:  # not a POSIX system: the record is the lock
    fcntl = None  # type: ignore[assignment]

BOOT_ID_FILE = Path("/proc/sys/kernel/random/boot_id")
#: errnos of a file system that does not do flock (the record-only fallback is used)
_NO_FLOCK = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL}
#: a refused flock is retried this long [s]: a reader's shared peek (:func:`holder`) is not a holder
RETRY_S = 0.25


@dataclass(frozen=True)
class Holder:
    """Who holds (or held) a run's lock: process id, host name, host boot id, start time (UTC, ISO 8601)."""

    pid: int
    host: str
    boot_id: str
    started: str

    def describe(self) -> str:
        """``pid 123, host node7``."""
        return f"pid {self.pid}, host {self.host}"

    def stale_reason(self) -> str | None:
        """Why this record cannot belong to a live process (None when it may: a live pid here, or another host)."""
        if self.host != socket.gethostname():
            return None
        if self.boot_id and boot_id() and self.boot_id != boot_id():
            return f"host {self.host} rebooted since"
        if not pid_alive(self.pid):
            return "the process is gone"
        return None


class RunLocked(Exception):
    """The run directory ``run_dir`` is locked by another process, ``holder`` (None: unreadable record)."""

    def __init__(self, run_dir: Path, holder: Holder | None) -> None:
        who = holder.describe() if holder else "its record is unreadable"
        super().__init__(f"{run_dir} is being trained by another process ({who})")
        self.run_dir, self.holder = Path(run_dir), holder


def boot_id() -> str:
    """This host's boot id ('' where there is none)."""
    try:
        return BOOT_ID_FILE.read_text().strip()
    except OSError:
        return ""


def pid_alive(pid: int) -> bool:
    """Is there a process ``pid`` on this host (one of another user counts)?"""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def me() -> Holder:
    """The record of this process, started now."""
    return Holder(os.getpid(), socket.gethostname(), boot_id(), time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))


def lock_path(run_dir: str | Path) -> Path:
    """The lock file of a run directory."""
    return Path(run_dir) / layout.LOCK_FILE


def read_record(path: Path) -> Holder | None:
    """The holder recorded in a lock file (None when absent, empty or unreadable)."""
    try:
        d = json.loads(path.read_text())
        return Holder(int(d["pid"]), str(d["host"]), str(d.get("boot_id", "")), str(d.get("started", "")))
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _write_record(fd: int, rec: Holder, took_over: dict[str, Any] | None) -> None:
    data = json.dumps({**asdict(rec), **({"took_over": took_over} if took_over else {})}, indent=1).encode()
    os.ftruncate(fd, 0)
    os.pwrite(fd, data + b"\n", 0)
    os.fsync(fd)


@dataclass
class RunLock:
    """A held run lock; :meth:`release` (or leaving the ``with`` block) removes the file and frees it."""

    run_dir: Path
    fd: int | None
    holder: Holder
    took_over: tuple[Holder | None, str] | None = None  # (the stale record, why it was stale)
    flock: bool = True

    @property
    def path(self) -> Path:
        """The lock file."""
        return lock_path(self.run_dir)

    def release(self) -> None:
        """Remove the lock file (while still holding it) and free the lock; a second call does nothing."""
        if self.fd is None:
            return
        try:
            if self.flock or read_record(self.path) == self.holder:
                self.path.unlink(missing_ok=True)
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None

    def __enter__(self) -> "RunLock":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def acquire(run_dir: str | Path, retry_s: float = RETRY_S) -> RunLock:
    """Lock ``run_dir`` (created if absent) for this process without waiting for another holder.

    Raises :class:`RunLocked` when a live process holds it. A leftover lock file (its process died,
    its host rebooted) is taken over: see :attr:`RunLock.took_over`.
    """
    rd = Path(run_dir)
    rd.mkdir(parents=True, exist_ok=True)
    path = lock_path(rd)
    if fcntl is None:
        return _acquire_record(rd)
    deadline = time.monotonic() + retry_s
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno in _NO_FLOCK:
                return _acquire_record(rd)
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            if time.monotonic() < deadline:
                time.sleep(0.05)
                continue
            raise RunLocked(rd, read_record(path)) from None
        try:  # the file may have been removed (released) between our open and our flock: lock the new one
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        old = read_record(path)
        rec = me()
        took = None
        if old is not None:
            took = (old, old.stale_reason() or "its process ended without removing it")
        _write_record(fd, rec, None if took is None else {**asdict(old), "why": took[1]})  # type: ignore[arg-type]
        return RunLock(rd, fd, rec, took)


def _acquire_record(rd: Path) -> RunLock:
    """The lock without flock: the lock file, created exclusively, is the lock (see the module doc)."""
    path = lock_path(rd)
    took = None
    for _ in range(3):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            old = read_record(path)
            why = old.stale_reason() if old is not None else None
            if old is None and time.time() - _mtime(path) < 10:
                time.sleep(0.2)  # being written by its creator
                continue
            if old is not None and why is None:
                raise RunLocked(rd, old) from None
            took = (old, why or "its record is unreadable")
            path.unlink(missing_ok=True)
            continue
        rec = me()
        _write_record(fd, rec, None if took is None or took[0] is None else {**asdict(took[0]), "why": took[1]})
        return RunLock(rd, fd, rec, took, flock=False)
    raise RunLocked(rd, read_record(path))


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def holder(run_dir: str | Path) -> Holder | None:
    """Who is writing ``run_dir`` now: the live holder of its lock, or None when it is not locked.

    A leftover lock file (no live holder) is not a lock. Takes nothing for longer than one
    non-blocking shared flock of an existing file; never creates one.
    """
    path = lock_path(run_dir)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except OSError as e:
                if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    return read_record(path) or Holder(0, "?", "", "")
                if e.errno not in _NO_FLOCK:
                    raise
            else:
                return None  # nobody holds it: a leftover record
        rec = read_record(path)  # no flock here: the record is the lock
        return rec if rec is not None and rec.stale_reason() is None else None
    finally:
        os.close(fd)


def locked_runs(tree: str | Path) -> list[tuple[Path, Holder]]:
    """(run directory, live holder) of every run under ``tree`` that a process is writing now, sorted."""
    root = Path(tree)
    if not root.is_dir():
        return []
    found = []
    for p in sorted(root.rglob(layout.LOCK_FILE)):
        h = holder(p.parent)
        if h is not None:
            found.append((p.parent, h))
    return found


def held_reason(h: Holder) -> str:
    """``being trained by pid 123, host node7, since 2026-…Z (its run directory is locked)``."""
    since = f", since {h.started}" if h.started else ""
    return f"being trained by {h.describe()}{since} (its run directory is locked)"


def describe_held(run: str, h: Holder) -> str:
    """``<run>: being trained by pid 123, host node7, since … (its run directory is locked)``."""
    return f"{run}: {held_reason(h)}"


__all__ = ["Holder", "RunLock", "RunLocked", "acquire", "boot_id", "describe_held", "held_reason", "holder", "lock_path", "locked_runs", "me", "pid_alive",
           "read_record"]
