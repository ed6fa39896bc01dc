"""A run's ``done.json`` read and checked: the stages use its values only once they are what training writes.

The file is received with the runs, so any byte of it may be wrong. :func:`read_done` returns the
record or raises :class:`BadDoneFile` with one line naming the file and what is wrong: not UTF-8,
not JSON, not an object, without the config hash, or with a value of the wrong
type or outside its range (``steps`` an integer >= 0, ``fraction_success`` in [0, 1], times and
memory finite and >= 0). Only a regular file of at most :data:`DONE_MAX_BYTES` is read.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

#: The key that says which config trained the run (the stages compare it first): always required.
REQUIRED: dict[str, str] = {"config_hash": "text"}
#: Keys the driver writes too (some versions not all of them), checked when present.
OPTIONAL: dict[str, str] = {
    "code_fingerprint": "text", "steps": "count", "fraction_success": "fraction",
    "wall_s": "amount", "cpu_s": "amount", "peak_rss_mb": "amount", "condition_wall_s": "amount",
    "condition_cpu_s": "amount", "condition_peak_rss_mb": "amount", "n_seeds_batched": "positive count",
    "ttt_median": "seconds or NaN", "trained": "bool", "run": "text", "condition": "text", "backend": "text",
    "versions": "object", "code": "object",
}
_KIND_TEXT = {"text": "a non-empty string", "count": "an integer >= 0", "positive count": "an integer >= 1",
              "fraction": "a number in [0, 1]", "amount": "a finite number >= 0",
              "seconds or NaN": "a finite number >= 0 or NaN", "bool": "true or false", "object": "an object"}


#: A done.json is about 1.5 KiB; anything above this is not one (and is not read).
DONE_MAX_BYTES = 1 << 20


class BadDoneFile(ValueError):
    """A done.json that is not what training writes; the message is one line naming the file."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _ok(kind: str, v: Any) -> bool:
    if kind == "text":
        return isinstance(v, str) and v != ""
    if kind == "count":
        return _is_int(v) and v >= 0
    if kind == "positive count":
        return _is_int(v) and v >= 1
    if kind == "fraction":
        return _is_num(v) and 0 <= v <= 1
    if kind == "amount":
        return _is_num(v) and math.isfinite(v) and v >= 0
    if kind == "seconds or NaN":
        return _is_num(v) and (math.isnan(v) or (math.isfinite(v) and v >= 0))
    if kind == "bool":
        return isinstance(v, bool)
    return isinstance(v, dict)


def check_done(done: Any, path: Path | str) -> dict[str, Any]:
    """``done`` if it is a record training writes; BadDoneFile naming ``path`` and the first bad key if not."""
    if not isinstance(done, dict):
        raise BadDoneFile(f"{path}: not a run record (a JSON object), got {type(done).__name__}")
    missing = [k for k in REQUIRED if k not in done]
    if missing:
        raise BadDoneFile(f"{path}: lacks {', '.join(missing)} (training writes the config hash into every "
                          f"done.json; without it the run cannot be told current or stale): retrain the run")
    for k, kind in (*REQUIRED.items(), *OPTIONAL.items()):
        if k in done and not _ok(kind, done[k]):
            raise BadDoneFile(f"{path}: '{k}' must be {_KIND_TEXT[kind]}, got {done[k]!r:.60}")
    return done


def read_done(path: Path | str) -> dict[str, Any]:
    """The checked record of a run's done.json (see the module docstring); OSError if it cannot be read."""
    from armrepro.validation.files import ReceivedFileError, check_received

    try:
        check_received(path, DONE_MAX_BYTES, "a done.json")
    except ReceivedFileError as err:
        raise BadDoneFile(str(err)) from None
    data = Path(path).read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise BadDoneFile(f"{path}: not UTF-8 text (byte {err.start}): a damaged done.json") from None
    try:
        done = json.loads(text)
    except json.JSONDecodeError as err:
        raise BadDoneFile(f"{path}: not JSON ({err.msg} at line {err.lineno} column {err.colno})") from None
    return check_done(done, path)


def read_done_or_empty(path: Path | str) -> dict[str, Any]:
    """A done.json's JSON object as it is (an extension's too), or {} when there is none to read: missing, not a
    bounded regular file, not UTF-8 JSON, or not an object. For tools that only describe a run (export, replay)."""
    from armrepro.validation.files import ReceivedFileError, check_received

    try:
        check_received(path, DONE_MAX_BYTES, "a done.json")
        done = json.loads(Path(path).read_bytes().decode("utf-8"))
    except (OSError, ReceivedFileError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return done if isinstance(done, dict) else {}


__all__ = ["DONE_MAX_BYTES", "BadDoneFile", "read_done_or_empty", "OPTIONAL", "REQUIRED", "check_done", "read_done"]
