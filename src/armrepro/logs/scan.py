"""The CRC-checked record scan of a reach log: what is intact, and what was lost where and why.

One pass reads an MCAP file's data section record by record with the ``mcap`` package's own
parsers (:class:`mcap.stream_reader.StreamReader`, :func:`mcap.stream_reader.breakup_chunk` with
chunk-CRC validation) and checks what the package leaves unchecked: the record framing (a record
must end where its length says and hold no padding, an unknown opcode is a flipped byte), the
data-section CRC of the ``DataEnd`` record, the summary CRC of the footer, and the chunk offsets
and message counts of the summary. A bad chunk is skipped and reading resumes at the next record:
the next one the verified summary indexes (chunks, metadata, ``DataEnd``), or else the next byte
offset holding a chunk that passes its CRC. Every skipped byte range becomes a :class:`Loss`.
Byte offsets count from the start of the file; chunks are numbered from 0 in file order.
"""

from __future__ import annotations

import bisect
import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.summary import Summary

__all__ = ["CorruptLogError", "LogScan", "Loss", "scan_log"]

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc
_DATA_END_SIZE = 1 + 8 + 4  # opcode, length, data_section_crc
_MIN_CHUNK_BODY = 8 + 8 + 8 + 4 + 4 + 8  # start/end time, size, crc, compression length, data length

_OPCODES = frozenset(int(op) for op in Opcode)

#: Records that belong to the summary section or the footer, never to the data section.
_SUMMARY_RECORDS = (AttachmentIndex, ChunkIndex, Footer, MetadataIndex, Statistics, SummaryOffset)

#: Loss kinds that mean corruption (the others mean a truncated file).
CORRUPT_KINDS = frozenset({"crc", "chunk", "garbled", "framing", "data-crc", "summary", "count"})


class CorruptLogError(ValueError):
    """A reach log is damaged (CRC mismatch, garbled record, truncation); the message starts with its path."""


@dataclass
class Loss:
    """Bytes ``[start, end)`` of a log that could not be used, and why (``kind`` in ``CORRUPT_KINDS`` or
    ``"truncated"``); ``chunks`` numbers the chunks lost in them (None: unknown, no verified summary)."""

    kind: str
    start: int
    end: int
    detail: str
    chunks: list[int] | None = field(default_factory=list)

    @property
    def corrupt(self) -> bool:
        """True for corruption (CRC mismatch, garbled bytes), False for a truncation."""
        return self.kind in CORRUPT_KINDS

    def describe(self) -> str:
        """One sentence: what is wrong, at which byte offsets, and which chunks it cost."""
        if self.kind != "garbled" or self.end <= self.start:
            return self.detail
        if self.chunks is None:
            lost = "the chunks in them are unknown: no verified summary"
        elif self.chunks:
            lost = f"chunk{'s' if len(self.chunks) > 1 else ''} {', '.join(map(str, self.chunks))} lost"
        else:
            lost = "no chunk starts in them"
        return f"{self.detail}; bytes {self.start}-{self.end} skipped ({lost})"


@dataclass
class LogScan:
    """What one scan of a log found: the intact records in file order, and the losses."""

    path: Path
    file_size: int
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    records: list[Message | Metadata] = field(default_factory=list)
    n_messages: int = 0
    n_chunks: int = 0  # chunks read intact
    first_chunk_start: int = -1
    good_end: int = 0  # file offset after the last intact record
    data_end: bool = False  # the DataEnd record was reached
    footer: bool = False  # a footer whose summary CRC checks out
    summary: Summary | None = None  # the summary, only when its CRC checks out
    losses: list[Loss] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """True if every record was read and every check passed."""
        return self.footer and self.data_end and not self.losses

    @property
    def corrupt(self) -> bool:
        """True if any loss is corruption rather than truncation."""
        return any(loss.corrupt for loss in self.losses)

    @property
    def chunks_lost(self) -> list[int]:
        """Numbers (from 0, file order) of the chunks known lost; without a summary some may be missing."""
        return sorted({k for loss in self.losses for k in (loss.chunks or [])})

    @property
    def bytes_lost(self) -> int:
        """Bytes that could not be read (skipped ranges, a cut-off tail)."""
        return sum(loss.end - loss.start for loss in self.losses)

    @property
    def messages_lost_estimate(self) -> int | None:
        """Messages lost: exact from a verified summary, else estimated from the kept chunks' density."""
        if self.summary is not None and self.summary.statistics is not None:
            return max(0, self.summary.statistics.message_count - self.n_messages)
        data_lost = [loss for loss in self.losses if loss.kind in ("crc", "chunk", "garbled", "truncated")
                     and not (self.data_end and loss.kind == "truncated")]
        if not data_lost:
            return 0
        lost = sum(loss.end - loss.start for loss in data_lost)
        inside = sum(loss.end - loss.start for loss in data_lost if loss.end <= self.good_end)
        span = self.good_end - self.first_chunk_start - inside
        if self.n_messages == 0 or self.first_chunk_start < 0 or span <= 0:
            return None
        return round(lost * self.n_messages / span)

    def describe(self) -> str:
        """All losses, one clause each."""
        return "; ".join(loss.describe() for loss in self.losses) or "intact"

    def error(self, what: str = "") -> CorruptLogError:
        """A :class:`CorruptLogError` naming the file and every loss."""
        return CorruptLogError(f"{self.path}: {what}{self.describe()}")


def _record_size(record: McapRecord) -> int:
    """Bytes ``record`` takes when written (opcode and length included): its size without padding."""
    if isinstance(record, Chunk):  # the two frequent records, without writing them out
        return 9 + _MIN_CHUNK_BODY + len(record.compression.encode()) + len(record.data)
    if isinstance(record, MessageIndex):
        return 9 + 2 + 4 + 16 * len(record.records)
    rb = RecordBuilder()
    record.write(rb)
    return rb.count


def _framing(buf: bytes, start: int) -> tuple[int, int] | None:
    """(opcode, end offset) of the record at ``start`` as its header says, or None if the header is cut."""
    if start + 9 > len(buf):
        return None
    opcode, length = struct.unpack_from("<BQ", buf, start)
    return opcode, start + 9 + length


def _plausible(buf: bytes, at: int) -> bool:
    """True if a record of a known opcode, ending inside the file, could start at byte ``at``."""
    frame = _framing(buf, at)
    return frame is not None and frame[0] in _OPCODES and frame[1] <= len(buf)


def _chunk_at(buf: bytes, i: int, limit: int) -> bool:
    """True if a chunk record that passes its CRC starts at byte ``i`` (and ends before ``limit``)."""
    if i + 9 + _MIN_CHUNK_BODY > limit:
        return False
    (length,) = struct.unpack_from("<Q", buf, i + 1)
    if length < _MIN_CHUNK_BODY or i + 9 + length > limit:
        return False
    (crc, clen) = struct.unpack_from("<II", buf, i + 9 + 24)
    if crc == 0 or clen > 16 or i + 9 + _MIN_CHUNK_BODY + clen > limit:
        return False
    (dlen,) = struct.unpack_from("<Q", buf, i + 9 + 32 + clen)
    if _MIN_CHUNK_BODY + clen + dlen != length:
        return False
    try:
        record = io.BytesIO(buf[i:i + 9 + length])
        chunk = next(StreamReader(record, skip_magic=True, emit_chunks=True).records)
    except Exception:  # not a chunk record after all
        return False
    return isinstance(chunk, Chunk) and _intact(chunk)


#: Largest MCAP file read [bytes]: a paper-profile evaluation log is a few MB.
MCAP_MAX_BYTES = 1 << 30
#: Largest uncompressed chunk [bytes] decompressed: the writer cuts chunks at 64 KiB
#: (``ReachLogWriter``), so a larger claim is a damaged or hostile header.
CHUNK_MAX_BYTES = 64 << 20


def _oversized(chunk: Chunk) -> bool:
    return int(chunk.uncompressed_size) > CHUNK_MAX_BYTES


def _intact(chunk: Chunk) -> bool:
    """True if a chunk decompresses (within :data:`CHUNK_MAX_BYTES`) and passes its CRC."""
    if _oversized(chunk):
        return False
    try:
        breakup_chunk(chunk, validate_crc=True)
    except Exception:  # any decompression, parse or CRC failure
        return False
    return True


def _tail(scan: LogScan, buf: bytes) -> int | None:
    """Check the footer's summary CRC and read the summary; returns the DataEnd offset it implies.

    Without the trailing magic, a footer counts only if its CRC checks out (the magic alone was hit);
    otherwise the file is taken as truncated and the data pass says where it ends.
    """
    size = len(buf)
    footer_at = size - len(MAGIC) - _FOOTER_SIZE
    magic = buf[-len(MAGIC):] == MAGIC

    def bad(start: int, detail: str) -> None:
        if magic:  # with its magic in place the end of the file is there: the footer is corrupt
            scan.losses.append(Loss("summary", start, size, detail))

    if footer_at < len(MAGIC) or buf[footer_at] != Opcode.FOOTER or struct.unpack_from(
            "<Q", buf, footer_at + 1)[0] != _FOOTER_SIZE - 9:
        bad(max(footer_at, 0), f"garbled footer record at byte offset {footer_at}")
        return None
    summary_start, _summary_offset_start, summary_crc = struct.unpack_from("<QQI", buf, footer_at + 9)
    end = summary_start if summary_start else footer_at
    if not len(MAGIC) + _DATA_END_SIZE <= end <= footer_at:
        bad(footer_at, f"garbled footer at byte offset {footer_at} (summary start {summary_start} is not "
                       f"inside the file)")
        return None
    covered = buf[end:footer_at + _FOOTER_SIZE - 4]
    if summary_crc and zlib.crc32(covered) != summary_crc:
        bad(end, f"CRC mismatch in the summary section and footer (bytes {end}-{size}: expected "
                 f"{summary_crc:#010x}, calculated {zlib.crc32(covered):#010x})")
        return None
    if not magic:
        scan.losses.append(Loss("summary", size - len(MAGIC), size,
                                f"garbled trailing magic at byte offset {size - len(MAGIC)}"))
    if summary_start:
        try:
            scan.summary = SeekingReader(io.BytesIO(buf), record_size_limit=size).get_summary()
        except Exception as exc:  # CRC-protected, so only a writer bug gets here
            scan.losses.append(Loss("summary", end, size, f"unreadable summary section at byte offset {end} "
                                    f"({type(exc).__name__}: {exc})"))
            return None
    scan.footer = True
    return end - _DATA_END_SIZE


def _anchors(scan: LogScan, data_end_at: int | None) -> list[int]:
    """Offsets where a record starts, from the verified summary: chunks, metadata, DataEnd."""
    if scan.summary is None:
        return []
    offs = {c.chunk_start_offset for c in scan.summary.chunk_indexes}
    offs |= {m.offset for m in scan.summary.metadata_indexes}
    if data_end_at is not None:
        offs.add(data_end_at)
    return sorted(offs)


def _resync(buf: bytes, after: int, anchors: list[int], limit: int) -> int | None:
    """The first offset after ``after`` to resume at: an indexed record, or a chunk passing its CRC."""
    if anchors:
        k = bisect.bisect_right(anchors, after)
        return anchors[k] if k < len(anchors) else None
    i = buf.find(b"\x06", after + 1, limit)
    while i != -1:
        if _chunk_at(buf, i, limit):
            return i
        i = buf.find(b"\x06", i + 1, limit)
    return None


class _Pass:
    """The data-section pass: segments of a StreamReader, a new one after each skipped range."""

    def __init__(self, scan: LogScan, buf: bytes, data_end_at: int | None) -> None:
        self.scan, self.buf = scan, buf
        self.anchors = _anchors(scan, data_end_at)
        self.chunk_offsets = sorted(c.chunk_start_offset for c in scan.summary.chunk_indexes) \
            if scan.summary is not None else []
        self.counted = True  # chunk numbers are known (no skipped range without a summary so far)
        self.seen_chunks = 0
        self.ok_chunks: set[int] = set()

    def chunk_no(self, start: int) -> int | None:
        """The number of the chunk starting at ``start`` (from 0, file order), if known."""
        if self.chunk_offsets:
            k = bisect.bisect_left(self.chunk_offsets, start)
            return k if k < len(self.chunk_offsets) and self.chunk_offsets[k] == start else None
        return self.seen_chunks if self.counted else None

    def label(self, start: int) -> str:
        k = self.chunk_no(start)
        return f"chunk {k} at byte offset {start}" if k is not None else f"the chunk at byte offset {start}"

    def skip(self, start: int, why: str) -> int | None:
        """Record the record at ``start`` as unreadable; the offset to resume at (None: the rest is lost)."""
        buf, size = self.buf, len(self.buf)
        resume = _resync(buf, start, self.anchors, size)
        frame = _framing(buf, start)
        if resume is None and not self.scan.footer and (frame is None or frame[1] > size or start >= size):
            detail = (f"the file ends at byte {size} before its DataEnd record (truncated)" if start >= size
                      else f"truncated at byte {size}: the record at byte offset {start} is incomplete")
            self.scan.losses.append(Loss("truncated", start, size, detail))
            return None
        if not self.chunk_offsets:
            self.counted = False
        self.scan.losses.append(Loss("garbled", start, size if resume is None else resume,
                                     f"garbled record at byte offset {start} ({why})",
                                     [] if self.chunk_offsets else None))
        return resume

    def run(self) -> None:
        pos: int | None = len(MAGIC)
        while pos is not None:
            pos = self.segment(pos)

    def segment(self, pos: int) -> int | None:
        """Read records from ``pos`` until the DataEnd (None) or a bad record (the offset to resume at)."""
        buf, scan = self.buf, self.scan
        bio = io.BytesIO(buf)
        bio.seek(pos)
        records = StreamReader(bio, skip_magic=True, emit_chunks=True, record_size_limit=len(buf)).records
        while True:
            start = bio.tell()
            frame = _framing(buf, start)
            try:
                record = next(records)
            except StopIteration:  # the reader stops only after a footer, which is skipped above
                return self.skip(start, "the reader stopped before the DataEnd record")
            except Exception as exc:  # a cut or garbled record: EndOfFile, struct.error, bad UTF-8, ...
                return self.skip(start, f"{type(exc).__name__}: {exc}".rstrip(": "))
            end = bio.tell()
            assert frame is not None  # the reader read a record header at start
            opcode, framed_end = frame
            if opcode not in _OPCODES:  # the reader skipped it silently: a flipped opcode byte
                return self.skip(start, f"unknown record opcode {opcode:#04x}")
            if isinstance(record, _SUMMARY_RECORDS) or (isinstance(record, Header) and start != len(MAGIC)):
                return self.skip(start, f"a {type(record).__name__} record inside the data section")
            true_end = start + _record_size(record)
            if true_end != framed_end:  # a length field lies: the record's, or one inside it
                claims = f"the record claims {framed_end - start} bytes, its content {true_end - start}"
                # An intact chunk is kept; reading resumes where a record plausibly starts.
                resume = next((at for at in (framed_end, true_end) if _plausible(buf, at)), None)
                if resume is None or not (isinstance(record, Chunk) and _intact(record)):
                    return self.skip(start, f"length fields disagree: {claims}")
                scan.losses.append(Loss("framing", start, start,
                                        f"garbled length field of {self.label(start)} ({claims})"))
                self.take_chunk(record, start, resume)
                return resume
            if isinstance(record, Chunk):
                self.take_chunk(record, start, end)
            elif isinstance(record, Schema):
                scan.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                scan.channels.setdefault(record.id, record)
            elif isinstance(record, Message):  # unchunked files
                scan.records.append(record)
                scan.n_messages += 1
            elif isinstance(record, Metadata):
                scan.records.append(record)
            elif isinstance(record, DataEnd):
                scan.data_end = True
                scan.good_end = end
                calculated = zlib.crc32(buf[:start])
                if record.data_section_crc and record.data_section_crc != calculated and not any(
                        loss.start < start for loss in scan.losses):
                    scan.losses.append(Loss(
                        "data-crc", start, start,
                        f"data-section CRC mismatch (expected {record.data_section_crc:#010x}, calculated "
                        f"{calculated:#010x}) although every chunk passed its CRC: a record outside the "
                        f"chunks (header, metadata, message index or chunk header) is corrupt"))
                return None
            scan.good_end = end

    def take_chunk(self, chunk: Chunk, start: int, end: int) -> None:
        """Keep the records of an intact chunk; record a loss for a bad one."""
        scan = self.scan
        try:
            if _oversized(chunk):  # refused before decompression
                raise ValueError(f"it declares {int(chunk.uncompressed_size) >> 20} MiB uncompressed, more than "
                                 f"the {CHUNK_MAX_BYTES >> 20} MiB a chunk can be")
            inner = breakup_chunk(chunk, validate_crc=True)
        except CRCValidationError as exc:
            scan.losses.append(Loss("crc", start, end, f"CRC mismatch in {self.label(start)} (expected "
                                    f"{exc.expected:#010x}, calculated {exc.actual:#010x})",
                                    [k for k in [self.chunk_no(start)] if k is not None]))
            inner = None
        except Exception as exc:  # bad compressed frame, garbled records inside a CRC-less chunk
            scan.losses.append(Loss("chunk", start, end, f"{self.label(start)} cannot be decoded "
                                    f"({type(exc).__name__}: {exc})".rstrip(": "),
                                    [k for k in [self.chunk_no(start)] if k is not None]))
            inner = None
        self.seen_chunks += 1
        scan.good_end = end
        if inner is None:
            return
        for r in inner:
            if isinstance(r, Schema):
                scan.schemas.setdefault(r.id, r)
            elif isinstance(r, Channel):
                scan.channels.setdefault(r.id, r)
            elif isinstance(r, Message):
                scan.records.append(r)
                scan.n_messages += 1
        if scan.first_chunk_start < 0:
            scan.first_chunk_start = start
        scan.n_chunks += 1
        self.ok_chunks.add(start)

    def cross_check(self) -> None:
        """Compare with the verified summary: every indexed chunk read, every channel's message count."""
        scan = self.scan
        if scan.summary is None:
            return
        for k, off in enumerate(self.chunk_offsets):
            if off in self.ok_chunks:
                continue
            home = [loss for loss in scan.losses if loss.kind == "garbled" and loss.start <= off < loss.end]
            for loss in home:
                assert loss.chunks is not None  # the summary is verified
                loss.chunks.append(k)
            if not home and not any(loss.start == off for loss in scan.losses):
                scan.losses.append(Loss("framing", off, off, f"chunk {k} at byte offset {off} (in the "
                                        f"summary's chunk index) was never reached", [k]))
        if scan.losses or scan.summary.statistics is None:
            return
        counts: dict[int, int] = {}
        for r in scan.records:
            if isinstance(r, Message):
                counts[r.channel_id] = counts.get(r.channel_id, 0) + 1
        for cid, n in sorted(scan.summary.statistics.channel_message_counts.items()):
            if counts.get(cid, 0) != n:
                topic = scan.summary.channels[cid].topic if cid in scan.summary.channels else f"channel {cid}"
                scan.losses.append(Loss("count", 0, 0, f"{topic}: read {counts.get(cid, 0)} messages, the "
                                        f"summary lists {n}"))


def scan_log(path: str | Path) -> LogScan:
    """Scan an MCAP file, checking every CRC; raises :class:`CorruptLogError` only if it is not MCAP, or not a
    regular file within :data:`MCAP_MAX_BYTES` (refused unread). A chunk that claims more than
    :data:`CHUNK_MAX_BYTES` uncompressed is a loss, never decompressed."""
    from armrepro.validation.files import ReceivedFileError, check_received

    path = Path(path)
    try:
        check_received(path, MCAP_MAX_BYTES, "an MCAP reach log")
    except ReceivedFileError as err:
        raise CorruptLogError(str(err)) from None
    buf = path.read_bytes()
    if buf[: len(MAGIC)] != MAGIC:
        raise CorruptLogError(f"{path}: not an MCAP file (it starts with {buf[: len(MAGIC)]!r})")
    scan = LogScan(path=path, file_size=len(buf))
    data_end_at = _tail(scan, buf)
    tail_losses = list(scan.losses)
    scan.losses.clear()
    p = _Pass(scan, buf, data_end_at)
    p.run()
    p.cross_check()
    if scan.summary is not None:
        for cid, ch in scan.summary.channels.items():
            scan.channels.setdefault(cid, ch)
        for sid, sch in scan.summary.schemas.items():
            scan.schemas.setdefault(sid, sch)
    if not scan.footer and scan.data_end and not tail_losses:
        scan.losses.append(Loss("truncated", scan.good_end, len(buf),
                                f"truncated at byte {len(buf)} inside the summary section (no footer)"))
    scan.losses.extend(tail_losses)
    return scan
