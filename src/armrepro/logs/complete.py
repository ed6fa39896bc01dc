"""A reach log read whole or not at all: anything short of the complete file is an error.

:func:`armrepro.logs.read_reach_log` salvages what it can from a damaged file and says so with an
:class:`~armrepro.logs.reader.IncompleteLogWarning`; a consumer that must not compute on part of a
log (a pipeline stage) reads it with :func:`read_complete_log` instead, which turns every such
warning, every read error and every internal inconsistency into an :class:`IncompleteLogError`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from armrepro.logs.reader import IncompleteLogWarning, ReachLog, read_reach_log
from armrepro.logs.schema import ABORT_METADATA, RECOVERY_METADATA


class IncompleteLogError(ValueError):
    """A reach log that is unreadable or not whole; the message names the file and what is wrong."""


def read_complete_log(path: str | Path, n_reaches: int | None = None) -> ReachLog:
    """Read a reach log that must be whole (and hold ``n_reaches`` reaches, if given).

    Raises :class:`IncompleteLogError` when the file is missing or unreadable, when the reader
    warns that it returned less than the whole file (truncation, CRC or index errors, reaches
    without summary, an aborted writer), when the file is a salvaged copy (``recover()``), when the
    reaches are not numbered 0, 1, ... (``n_reaches`` of them), or when a reach has other than
    ``n_steps + 1`` logged steps (steps 0 .. n_steps).
    """
    path = Path(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", IncompleteLogWarning)
            log = read_reach_log(path)
    except IncompleteLogWarning as w:
        text = str(w)
        raise IncompleteLogError(text if text.startswith(str(path)) else f"{path}: {text}") from None
    except Exception as exc:  # missing file, not an MCAP file, corrupt records, bad JSON, ...
        text = f"{type(exc).__name__}: {exc}"
        raise IncompleteLogError(text if str(path) in text else f"{path}: unreadable ({text})") from exc

    def fail(why: str) -> None:
        raise IncompleteLogError(f"{path}: {why}")

    if log.recovered:
        fail("read from its complete chunks only (no valid footer/summary)")
    for name, what in ((RECOVERY_METADATA, "a copy salvaged by recover() from a damaged log"),
                       (ABORT_METADATA, "written by an aborted writer")):
        if name in log.metadata:
            fail(f"{what} (metadata {name}: {log.metadata[name]})")
    if log.incomplete_reaches:
        fail(f"reaches without /reach/summary: {log.incomplete_reaches[:10]}")
    ids = [int(r) for r in log.reaches["reach"]]
    want = list(range(n_reaches if n_reaches is not None else len(ids)))
    if ids != want:
        shown = ids if len(ids) <= 10 else ids[:5] + ["..."] + ids[-3:]
        fail(f"reach summaries {shown} ({len(ids)}) are not reaches 0 .. {len(want) - 1} ({len(want)})")
    counts = log.steps.groupby("reach").size().to_dict()
    for reach, n_steps in zip(ids, log.reaches["n_steps"]):
        if counts.get(reach, 0) != int(n_steps) + 1:
            fail(f"reach {reach} has {counts.get(reach, 0)} logged steps, its summary says steps "
                 f"0 .. {int(n_steps)}")
    extra = sorted(set(counts) - set(ids))
    if extra:
        fail(f"steps of reaches {extra[:10]} that have no summary")
    return log


__all__ = ["IncompleteLogError", "read_complete_log"]
