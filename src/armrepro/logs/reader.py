"""Reading reach logs back into pandas, and salvaging truncated ones (recovery)."""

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
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.well_known import MessageEncoding
from mcap.writer import CompressionType, Writer

from armrepro.arm.params import MUSCLE_NAMES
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
    "IncompleteLogWarning", "ReachLog", "TruncatedLogWarning", "iter_topic", "read_reach_log", "recover",
]

_MAGIC = b"\x89MCAP0\r\n"


class IncompleteLogWarning(UserWarning):
    """A reach log is readable but incomplete (reaches without summary, or an aborted writer)."""


class TruncatedLogWarning(IncompleteLogWarning):
    """A reach log had no valid footer/summary and was read from its complete chunks only."""


class _JsonDecoderFactory(DecoderFactory):
    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Any:
        return json.loads if message_encoding == MessageEncoding.JSON else None


@dataclass
class ReachLog:
    """An evaluation log read back: one row per step and per reach, metadata and loss report.

    ``steps`` also holds steps of reaches that have no summary (listed in ``incomplete_reaches``).
    ``bytes_lost`` counts the unreadable bytes after the last complete record of a truncated file;
    ``messages_lost_estimate`` estimates the messages in those bytes (None when it cannot be
    estimated). Both are lower bounds: what was cut off, or still buffered in a killed writer's
    memory, cannot be counted; ``incomplete_reaches`` names the reaches whose summary is missing.
    """

    steps: pd.DataFrame
    reaches: pd.DataFrame
    metadata: dict[str, dict[str, str]]
    recovered: bool = False
    bytes_lost: int = 0
    messages_lost_estimate: int | None = 0
    incomplete_reaches: list[int] = field(default_factory=list)
    path: Path | None = None


@dataclass
class _Salvage:
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    records: list[Message | Metadata] = field(default_factory=list)
    n_messages: int = 0
    n_chunks: int = 0
    first_chunk_start: int = -1
    good_end: int = 0  # file offset after the last complete record
    file_size: int = 0
    data_complete: bool = False  # a DataEnd record was reached: no message was lost
    footer: bool = False
    error: str = ""

    @property
    def bytes_lost(self) -> int:
        return 0 if self.footer else self.file_size - self.good_end

    @property
    def messages_lost_estimate(self) -> int | None:
        if self.data_complete or self.bytes_lost == 0:
            return 0
        if self.n_messages == 0 or self.first_chunk_start < 0 or self.good_end <= self.first_chunk_start:
            return None
        return round(self.bytes_lost * self.n_messages / (self.good_end - self.first_chunk_start))


def _salvage(path: Path) -> _Salvage:
    """Read every complete record of a possibly truncated MCAP file, in file order."""
    out = _Salvage(file_size=path.stat().st_size)
    with open(path, "rb") as f:
        head = f.read(len(_MAGIC))
        if head != _MAGIC[: len(head)]:
            raise ValueError(f"{path}: not an MCAP file (it starts with {head!r})")
        f.seek(0)
        reader = StreamReader(f, skip_magic=False, emit_chunks=True, record_size_limit=out.file_size)
        records = reader.records
        while True:
            try:
                record = next(records)
                if isinstance(record, Chunk):
                    inner = breakup_chunk(record, validate_crc=True)
                else:
                    inner = [record]
            except StopIteration:
                break
            except Exception as exc:  # EndOfFile, short or corrupt record, CRC mismatch, bad zstd frame
                out.error = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
                break
            end = f.tell()
            if isinstance(record, Chunk):
                n = 0
                for r in inner:
                    if isinstance(r, Schema):
                        out.schemas.setdefault(r.id, r)
                    elif isinstance(r, Channel):
                        out.channels.setdefault(r.id, r)
                    elif isinstance(r, Message):
                        out.records.append(r)
                        n += 1
                if out.first_chunk_start < 0:
                    out.first_chunk_start = out.good_end
                out.n_chunks += 1
                out.n_messages += n
            elif isinstance(record, Schema):
                out.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                out.channels.setdefault(record.id, record)
            elif isinstance(record, Message):  # unchunked files
                out.records.append(record)
                out.n_messages += 1
            elif isinstance(record, Metadata):
                out.records.append(record)
            elif isinstance(record, DataEnd):
                out.data_complete = True
            elif isinstance(record, Footer):
                out.footer = True
            out.good_end = end
    return out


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
    # Inner joins drop a step whose messages were split by a truncation; file order is kept.
    steps = state.merge(exc, on=keys, how="inner").merge(act, on=keys, how="inner")
    steps = steps.merge(target, on=keys, how="left")
    target_cols = ["target_q1", "target_q2", "target_x", "target_y", "radius"]
    steps[target_cols] = steps.groupby("reach", sort=False)[target_cols].ffill()
    steps = steps[list(STEP_COLUMNS)].reset_index(drop=True)
    reaches = _typed_frame(by_topic[TOPIC_SUMMARY], REACH_COLUMNS)
    return steps, reaches


def _read_indexed(path: Path) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, str]]]:
    by_topic: dict[str, list[dict[str, Any]]] = {t: [] for t in NUMERIC_TOPICS}
    with open(path, "rb") as f:
        f.seek(-len(_MAGIC), os.SEEK_END)
        if f.read(len(_MAGIC)) != _MAGIC:
            raise ValueError("the file does not end with the MCAP magic (no footer)")
        f.seek(0)
        reader = make_reader(f, validate_crcs=True, decoder_factories=[_JsonDecoderFactory()])
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise ValueError("the file has no summary section")
        for _schema, channel, _message, decoded in reader.iter_decoded_messages(
                topics=list(NUMERIC_TOPICS), log_time_order=False):
            by_topic[channel.topic].append(decoded)
        counts = summary.statistics.channel_message_counts
        for cid, channel in summary.channels.items():
            if channel.topic in by_topic and counts.get(cid, 0) != len(by_topic[channel.topic]):
                raise ValueError(f"{channel.topic}: read {len(by_topic[channel.topic])} messages, "
                                 f"the summary lists {counts.get(cid, 0)}")
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return by_topic, metadata


def _from_salvage(s: _Salvage) -> tuple[dict[str, list[dict[str, Any]]], dict[str, dict[str, str]]]:
    by_topic: dict[str, list[dict[str, Any]]] = {t: [] for t in NUMERIC_TOPICS}
    metadata: dict[str, dict[str, str]] = {}
    topic_of = {cid: ch.topic for cid, ch in s.channels.items()}
    for r in s.records:
        if isinstance(r, Metadata):
            metadata[r.name] = dict(r.metadata)
        else:
            rows = by_topic.get(topic_of.get(r.channel_id, ""))
            if rows is not None:
                rows.append(json.loads(r.data))
    return by_topic, metadata


def _ordered_missing(steps: pd.DataFrame, reaches: pd.DataFrame) -> list[int]:
    done = set(reaches["reach"].tolist())
    return [int(r) for r in pd.unique(steps["reach"]) if int(r) not in done]


def _short_list(values: list[int], limit: int = 10) -> str:
    shown = ", ".join(str(v) for v in values[:limit])
    return f"[{shown}{', ...' if len(values) > limit else ''}] ({len(values)})"


def read_reach_log(path: str | Path) -> ReachLog:
    """Read a reach log into pandas; a truncated file is read from its complete chunks, with a warning."""
    path = Path(path)
    if not path.exists():
        part = path.with_name(path.name + ".part")
        hint = f"; an unfinished {part.name} exists (read it, or salvage it with recover())" \
            if part.exists() else ""
        raise FileNotFoundError(f"{path}: no such reach log{hint}")
    salvage: _Salvage | None = None
    index_error = ""
    try:
        by_topic, metadata = _read_indexed(path)
    except Exception as exc:  # no footer/summary (truncated, killed writer), or a corrupt index
        index_error = f"{type(exc).__name__}: {exc}"
        salvage = _salvage(path)
        by_topic, metadata = _from_salvage(salvage)
    steps, reaches = _frames(by_topic)
    missing = _ordered_missing(steps, reaches)
    log = ReachLog(steps=steps, reaches=reaches, metadata=metadata, incomplete_reaches=missing, path=path)

    if salvage is not None:
        log.recovered = True
        log.bytes_lost = salvage.bytes_lost
        log.messages_lost_estimate = salvage.messages_lost_estimate
        per_step = (salvage.n_messages / len(steps)) if len(steps) else None
        est = log.messages_lost_estimate
        lost = (f"~{est} messages" if est is not None else "an unknown number of messages") + (
            f", ~{round(est / per_step)} steps" if est is not None and per_step else "")
        last = (f"; last complete step: reach {steps['reach'].iat[-1]} step {steps['step'].iat[-1]}"
                if len(steps) else "")
        why = ("no valid MCAP footer/summary (file truncated, or its writer was killed before close())"
               if not salvage.footer else f"its index could not be used ({index_error})")
        warnings.warn(
            f"{path}: {why}; kept {salvage.n_chunks} complete chunks = {salvage.n_messages} messages, "
            f"{len(steps)} steps, {len(reaches)} reach summaries; {log.bytes_lost} of {salvage.file_size} "
            f"bytes after the last complete record are unreadable ({lost} lost in them; data cut off "
            f"or never written by a killed writer cannot be counted){last}; reaches with steps "
            f"but no /reach/summary: {_short_list(missing)}. Salvage with "
            f"armrepro.logs.recover(src, dst).",
            TruncatedLogWarning, stacklevel=2)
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
    """Copy every complete chunk (and metadata) of a possibly truncated MCAP file into a valid file."""
    src, dst = Path(src), Path(dst)
    s = _salvage(src)
    tmp = dst.with_name(dst.name + ".recover.part")
    schema_map: dict[int, int] = {}
    channel_map: dict[int, int] = {}
    with open(tmp, "wb") as f:
        w = Writer(f, chunk_size=64 * 1024, compression=CompressionType.ZSTD)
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
        })
        w.finish()
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, dst)
    return kept


def iter_topic(path: str | Path, topic: str) -> Iterator[tuple[int, dict[str, Any]]]:
    """Yield (log_time, decoded JSON message) of one topic of a complete log, in file order."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[_JsonDecoderFactory()])
        for _s, _c, message, decoded in reader.iter_decoded_messages(topics=[topic], log_time_order=False):
            yield message.log_time, decoded
