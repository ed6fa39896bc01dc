"""A run's ``done.json``: one typed record (:class:`DoneRecord`), one writer (:func:`write_done`), one reader (:func:`read_done`).

The run driver writes the record last, when a run is finished (``armrepro.runs.driver``); the driver's
skip and resume, the progress line and the stages read it back. The file is received with the runs,
so any byte of it may be wrong: :func:`read_done` returns the record or raises :class:`BadDoneFile`
with one line naming the file and what is wrong: not UTF-8, not JSON, not an object, without the
config hash, or with a value of the wrong type or outside its range (``steps`` an integer >= 0,
``fraction_success`` in [0, 1], times [s] and memory [MB] finite and >= 0). Only a regular file of at
most :data:`DONE_MAX_BYTES` is read. A record written by an older version lacks some keys (only the
config hash is required): those fields are None, and absent from the record's mapping view too.

A :class:`DoneRecord` is also a read-only mapping of the JSON object as written (``record["steps"]``,
``record.get("backend", "sb3")``), so code that describes a run reads it as it reads the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

#: A done.json is about 1.5 KiB; anything above this is not one (and is not read).
DONE_MAX_BYTES = 1 << 20

_KIND_TEXT = {"text": "a non-empty string", "count": "an integer >= 0", "positive count": "an integer >= 1",
              "fraction": "a number in [0, 1]", "amount": "a finite number >= 0",
              "seconds or NaN": "a finite number >= 0 or NaN", "bool": "true or false", "object": "an object"}


def _kind(kind: str) -> Any:
    """A record field that holds a value of ``kind`` (checked on reading); None = not in the file."""
    return field(default=None, metadata={"kind": kind})


@dataclass(frozen=True, eq=False)
class DoneRecord(Mapping[str, Any]):
    """What a finished run's done.json holds, in the order it is written; every field but the hash is optional."""

    config_hash: str = field(metadata={"kind": "text"})  # the config that trained it (identity.config_hash)
    code_fingerprint: str | None = _kind("text")  # the code that trained it (identity.code_fingerprint()["id"])
    code: dict[str, Any] | None = _kind("object")  # identity.code_fingerprint(): id, sources digest, libraries
    run: str | None = _kind("text")  # its path under the runs root (layout.RunKey.relpath)
    condition: str | None = _kind("text")  # DDPG, DDPG-HER, TD3, TD3-HER, ...
    steps: int | None = _kind("count")  # env steps trained
    fraction_success: float | None = _kind("fraction")  # of the final evaluation's reaches
    ttt_median: float | None = _kind("seconds or NaN")  # [s] median time to target of its successes; NaN: none
    trained: bool | None = _kind("bool")  # the final evaluation acquired a target (the paper's Table I rule)
    wall_s: float | None = _kind("amount")  # [s] its share of the training process's wall time
    cpu_s: float | None = _kind("amount")  # [s] its share of the process's CPU time
    peak_rss_mb: float | None = _kind("amount")  # [MB] its share of the process's peak resident memory
    versions: dict[str, Any] | None = _kind("object")  # identity.library_versions() and the backend
    backend: str | None = _kind("text")  # sb3 | batched
    n_seeds_batched: int | None = _kind("positive count")  # seeds trained together in the process
    condition_wall_s: float | None = _kind("amount")  # [s] the process's wall time
    condition_cpu_s: float | None = _kind("amount")  # [s] the process's CPU time
    condition_peak_rss_mb: float | None = _kind("amount")  # [MB] the process's peak resident memory
    #: keys of the file beyond these fields (a newer version's), kept as read and written back after them
    extra: dict[str, Any] = field(default_factory=dict, metadata={"kind": None})

    # --- the JSON object ----------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """The JSON object of the file: the fields that are set, in order, then :attr:`extra`."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"
               and getattr(self, f.name) is not None}
        return {**out, **self.extra}

    def to_json(self) -> str:
        """The file's text (2-space indent, the keys in the written order)."""
        return json.dumps(self.as_dict(), indent=2)

    @classmethod
    def from_dict(cls, data: Any, path: Path | str = "done.json") -> DoneRecord:
        """The record of a done.json's object, checked; BadDoneFile naming ``path`` and the first bad key if not."""
        check_done(data, path)
        known = {f.name for f in fields(cls)} - {"extra"}
        return cls(**{k: v for k, v in data.items() if k in known},
                   extra={k: v for k, v in data.items() if k not in known})

    # --- the read-only mapping view (as the file reads) ----------------------------------
    def __getitem__(self, key: str) -> Any:
        return self.as_dict()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.as_dict())

    def __len__(self) -> int:
        return len(self.as_dict())


#: {key: kind} of every record field, the config hash first; the kinds are :data:`_KIND_TEXT`'s.
KINDS: dict[str, str] = {f.name: f.metadata["kind"] for f in fields(DoneRecord) if f.metadata.get("kind")}
#: The key that says which config trained the run (the stages compare it first): always required.
REQUIRED: dict[str, str] = {"config_hash": KINDS["config_hash"]}
#: Keys the driver writes too (some versions not all of them), checked when present.
OPTIONAL: dict[str, str] = {k: v for k, v in KINDS.items() if k not in REQUIRED}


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
    for k, kind in KINDS.items():
        if k in done and not _ok(kind, done[k]):
            raise BadDoneFile(f"{path}: '{k}' must be {_KIND_TEXT[kind]}, got {done[k]!r:.60}")
    return done


def write_done(path: Path | str, record: DoneRecord) -> None:
    """Write ``record`` to ``path`` atomically (a temp file, then one rename): the one writer of a run's done.json."""
    from armrepro.runs.artifacts import write_atomic

    write_atomic(Path(path), record.to_json())


def read_done(path: Path | str) -> DoneRecord:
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
    return DoneRecord.from_dict(done, path)


def read_done_or_none(path: Path | str) -> DoneRecord | None:
    """:func:`read_done`, or None when the run has no record to read: missing, unreadable or damaged (the driver
    then trains the run again, and the progress line counts it as unfinished)."""
    try:
        return read_done(path)
    except (OSError, BadDoneFile):
        return None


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


__all__ = ["DONE_MAX_BYTES", "KINDS", "OPTIONAL", "REQUIRED", "BadDoneFile", "DoneRecord", "check_done", "read_done",
           "read_done_or_empty", "read_done_or_none", "write_done"]
