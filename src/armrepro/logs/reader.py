"""Reading reach logs back into pandas with every CRC checked, and salvaging damaged ones (recovery)."""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.records import Message, Metadata
from mcap.writer import CompressionType, Writer

from armrepro.arm.params import MUSCLE_NAMES
from armrepro.logs.scan import CorruptLogError, LogScan, scan_log
from armrepro.logs.schema import (
    ABORT_METADATA,
    BOOL_COLUMNS,
    INT_COLUMNS,
    NUMERIC_TOPICS,
    REACH_COLUMNS,
    RECOVERY_METADATA,
    STATE_FIELDS,
    STEP_COLUMNS,
    TARGET_FIELDS,
    TOPIC_ACTIVATION,
    TOPIC_EXCITATION,
    TOPIC_STATE,
    TOPIC_SUMMARY,
    TOPIC_TARGET,
)
from armrepro.version import __version__

__all__ = [
    "CorruptLogError", "CorruptLogWarning", "IncompleteLogWarning", "ReachLog", "TruncatedLogWarning",
    "iter_topic", "read_reach_log", "recover",
]


class IncompleteLogWarning(UserWarning):
    """A reach log is readable but incomplete: what was read is less than the whole file (or unverified)."""


class TruncatedLogWarning(IncompleteLogWarning):
    """A reach log had no valid footer/summary and was read from its complete chunks only."""


class CorruptLogWarning(IncompleteLogWarning):
    """A reach log is corrupt (CRC mismatch, garbled record); it was read from its intact chunks only."""


@dataclass
class ReachLog:
    """An evaluation log read back: one row per step and per reach, metadata and loss report.

    ``steps`` also holds steps of reaches that have no summary (listed in ``incomplete_reaches``).
    ``bytes_lost`` counts the unreadable bytes of a damaged file (skipped bad chunks, a cut-off
    tail); ``messages_lost_estimate`` is the messages lost in them: exact when the file's summary
    survived, else estimated from the message density of the kept chunks (None when it cannot be
    estimated); for a truncated file both are lower bounds: what was cut off, or still buffered in
    a killed writer's memory, cannot be counted. ``incomplete_reaches`` names the reaches whose
    summary is missing; ``losses`` says what was lost where and why, one sentence each, and
    ``chunks_lost`` numbers the lost chunks (from 0, in file order; complete only when the file's
    summary survived). A kept step whose reach lost every ``/reach/target`` message at or before
    it has NaN target columns.
    """

    steps: pd.DataFrame
    reaches: pd.DataFrame
    metadata: dict[str, dict[str, str]]
    recovered: bool = False
    bytes_lost: int = 0
    messages_lost_estimate: int | None = 0
    incomplete_reaches: list[int] = field(default_factory=list)
    path: Path | None = None
    losses: list[str] = field(default_factory=list)
    chunks_lost: list[int] = field(default_factory=list)


def _typed_frame(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> pd.DataFrame:
    data: dict[str, Any] = {}
    for c in columns:
        values = [row.get(c) for row in rows]
        if c in INT_COLUMNS:
            data[c] = np.array(values, dtype=np.int64)
        elif c in BOOL_COLUMNS:
            data[c] = np.array(values, dtype=bool)
        else:
            data[c] = np.array([np.nan if v is None else v for v in values], dtype=np.float64)
    return pd.DataFrame(data, columns=list(columns))


def _frames(by_topic: dict[str, list[dict[str, Any]]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    state = _typed_frame(by_topic[TOPIC_STATE], STATE_FIELDS)
    muscles = tuple(MUSCLE_NAMES)
    exc = _typed_frame(by_topic[TOPIC_EXCITATION], ("reach", "step") + muscles)
    exc.columns = ["reach", "step"] + [f"exc_{m}" for m in muscles]
    act = _typed_frame(by_topic[TOPIC_ACTIVATION], ("reach", "step") + muscles)
    act.columns = ["reach", "step"] + [f"act_{m}" for m in muscles]
    target = _typed_frame(by_topic[TOPIC_TARGET], ("reach", "step") + TARGET_FIELDS)
    target.columns = ["reach", "step", "target_q1", "target_q2", "target_x", "target_y", "radius"]
    keys = ["reach", "step"]
    # Inner joins drop a step whose messages were split by a truncation or a lost chunk.
    steps = state.merge(exc, on=keys, how="inner").merge(act, on=keys, how="inner")
    # Each step takes its reach's latest target at or before it, also when the step that target
    # came with was dropped; file order is kept.
    steps["_row"] = np.arange(len(steps))
    steps = pd.merge_asof(steps.sort_values("step", kind="stable"), target.sort_values("step", kind="stable"),
                          on="step", by="reach", direction="backward")
    steps = steps.sort_values("_row")[list(STEP_COLUMNS)].reset_index(drop=True)
    reaches = _typed_frame(by_topic[TOPIC_SUMMARY], REACH_COLUMNS)
    return steps, reaches


def _decode(scan: LogScan) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, str]]]:
    """The numeric topics' JSON messages and the metadata records of a scan, in file order."""
    by_topic: dict[str, list[dict[str, Any]]] = {t: [] for t in NUMERIC_TOPICS}
    metadata: dict[str, dict[str, str]] = {}
    topic_of = {cid: ch.topic for cid, ch in scan.channels.items()}
    for r in scan.records:
        if isinstance(r, Metadata):
            metadata[r.name] = dict(r.metadata)
            continue
        rows = by_topic.get(topic_of.get(r.channel_id, ""))
        if rows is not None:
            rows.append(_json(scan.path, r))
    return by_topic, metadata


def _json(path: Path, message: Message) -> Any:
    """A message's JSON payload; CorruptLogError (naming the file) if it is not JSON."""
    try:
        return json.loads(message.data)
    except ValueError as exc:  # only possible in a chunk without CRC
        raise CorruptLogError(f"{path}: message at log time {message.log_time} ns of channel "
                              f"{message.channel_id} is not JSON ({exc})") from None


def _usable(scan: LogScan) -> int:
    """Messages of the scan whose channel is known."""
    return sum(1 for r in scan.records if isinstance(r, Message) and r.channel_id in scan.channels)


def _ordered_missing(steps: pd.DataFrame, reaches: pd.DataFrame) -> list[int]:
    done = set(reaches["reach"].tolist())
    return [int(r) for r in pd.unique(steps["reach"]) if int(r) not in done]


def _short_list(values: list[int], limit: int = 10) -> str:
    shown = ", ".join(str(v) for v in values[:limit])
    return f"[{shown}{', ...' if len(values) > limit else ''}] ({len(values)})"


def read_reach_log(path: str | Path) -> ReachLog:
    """Read a reach log into pandas, every CRC checked; a damaged file is read from its intact chunks.

    Whenever less than the whole, verified file is returned, an :class:`IncompleteLogWarning` is
    emitted: :class:`CorruptLogWarning` (CRC mismatch, garbled record: the bad chunks are skipped,
    the intact ones after them kept), :class:`TruncatedLogWarning` (no footer: read up to the cut),
    or the plain class (reaches without summary, an aborted writer). Raises
    :class:`CorruptLogError` only when nothing usable is left (no intact message, or not MCAP).
    """
    path = Path(path)
    if not path.exists():
        part = path.with_name(path.name + ".part")
        hint = f"; an unfinished {part.name} exists (read it, or salvage it with recover())" \
            if part.exists() else ""
        raise FileNotFoundError(f"{path}: no such reach log{hint}")
    scan = scan_log(path)
    empty_but_whole = scan.data_end and not any(loss.start < scan.good_end for loss in scan.losses)
    if not scan.complete and _usable(scan) == 0 and not empty_but_whole:
        raise scan.error("nothing usable could be read: ")
    by_topic, metadata = _decode(scan)
    steps, reaches = _frames(by_topic)
    missing = _ordered_missing(steps, reaches)
    log = ReachLog(steps=steps, reaches=reaches, metadata=metadata, incomplete_reaches=missing, path=path,
                   losses=[loss.describe() for loss in scan.losses], chunks_lost=scan.chunks_lost)

    if not scan.complete:
        log.recovered = True
        log.bytes_lost = scan.bytes_lost
        log.messages_lost_estimate = scan.messages_lost_estimate
        per_step = (scan.n_messages / len(steps)) if len(steps) else None
        est = log.messages_lost_estimate
        lost = (f"~{est} messages" if est is not None else "an unknown number of messages") + (
            f", ~{round(est / per_step)} steps" if est is not None and per_step else "")
        last = (f"; last complete step: reach {steps['reach'].iat[-1]} step {steps['step'].iat[-1]}"
                if len(steps) else "")
        where = "after the last complete record"
        if scan.corrupt:
            why, category, where = f"corrupt: {scan.describe()}", CorruptLogWarning, "in the damaged parts"
        else:
            why = (f"no valid MCAP footer/summary (file truncated, or its writer was killed before close()): "
                   f"{scan.describe()}")
            category = TruncatedLogWarning
        warnings.warn(
            f"{path}: {why}; kept {scan.n_chunks} complete chunks = {scan.n_messages} messages, "
            f"{len(steps)} steps, {len(reaches)} reach summaries; {log.bytes_lost} of {scan.file_size} "
            f"bytes {where} are unreadable ({lost} lost in them; data cut off or never written by a killed "
            f"writer cannot be counted){last}; reaches with steps but no /reach/summary: "
            f"{_short_list(missing)}. Salvage with armrepro.logs.recover(src, dst).",
            category, stacklevel=2)
    elif missing or ABORT_METADATA in metadata:
        notes = []
        if ABORT_METADATA in metadata:
            notes.append(f"the writer was aborted ({metadata[ABORT_METADATA].get('reason', '')})")
        if RECOVERY_METADATA in metadata:
            rec = metadata[RECOVERY_METADATA]
            notes.append(f"salvaged by recover() from {rec.get('source', '?')} "
                         f"({rec.get('bytes_lost', '?')} bytes unreadable there)")
        prefix = "".join(f"{n}; " for n in notes)
        warnings.warn(f"{path}: {prefix}reaches with steps but no /reach/summary: {_short_list(missing)}",
                      IncompleteLogWarning, stacklevel=2)
    return log


def recover(src: str | Path, dst: str | Path) -> int:
    """Copy every intact chunk's messages (and the metadata) of a damaged MCAP file into a valid file."""
    src, dst = Path(src), Path(dst)
    s = scan_log(src)
    tmp = dst.with_name(dst.name + ".recover.part")
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    with open(tmp, "wb") as f:
        w = Writer(f, chunk_size=64 * 1024, compression=CompressionType.ZSTD, enable_data_crcs=True)
        w.start(profile="", library=f"armrepro {__version__} recover")
        for sid in sorted(s.schemas):
            sch = s.schemas[sid]
            schema_map[sid] = w.register_schema(sch.name, sch.encoding, sch.data)
        for cid in sorted(s.channels):
            ch = s.channels[cid]
            channel_map[cid] = w.register_channel(ch.topic, ch.message_encoding,
                                                  schema_map.get(ch.schema_id, 0), dict(ch.metadata))
        kept = 0
        for r in s.records:
            if isinstance(r, Metadata):
                w.add_metadata(r.name, dict(r.metadata))
            elif r.channel_id in channel_map:
                w.add_message(channel_map[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence)
                kept += 1
        w.add_metadata(RECOVERY_METADATA, {
            "source": src.name, "messages_kept": str(kept), "chunks_kept": str(s.n_chunks),
            "bytes_lost": str(s.bytes_lost),
            "messages_lost_estimate": "unknown" if s.messages_lost_estimate is None
            else str(s.messages_lost_estimate),
            "losses": s.describe(),
        })
        w.finish()
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, dst)
    return kept


def iter_topic(path: str | Path, topic: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """Yield (log_time in ns, decoded JSON message) of one topic of a complete log, in file order.

    Strict: the whole file is checked first (every CRC, the framing, the summary's counts); a
    truncated or corrupt file raises :class:`CorruptLogError` naming it, before anything is yielded.
    """
    path = Path(path)
    scan = scan_log(path)
    if not scan.complete:
        raise scan.error()
    wanted = {cid for cid, ch in scan.channels.items() if ch.topic == topic}
    messages = [r for r in scan.records if isinstance(r, Message) and r.channel_id in wanted]
    for message in messages:
        yield message.log_time, _json(path, message)
