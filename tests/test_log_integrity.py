"""Damaged reach logs: CRC-checked reading, salvage past bad chunks, errors naming the file; animation."""

import io
import json
import re
import struct
import warnings
import zlib

import numpy as np
import pandas as pd
import pytest
import zstandard
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader, breakup_chunk
from PIL import Image
from test_mcaplog import make_reaches, write_log

from armrepro.controllers.animation import main as animation_main
from armrepro.logs import (
    CorruptLogError,
    CorruptLogWarning,
    IncompleteLogWarning,
    TruncatedLogWarning,
    iter_topic,
    read_reach_log,
    recover,
)

STEP_TOPICS = ("/arm/state", "/muscle/excitation", "/muscle/activation")
TARGET_COLUMNS = ["target_q1", "target_q2", "target_x", "target_y", "radius"]
CHUNK_HEAD = 9 + 8 + 8 + 8 + 4 + 4  # opcode, length, start/end time, uncompressed size, CRC, compr. length


class Layout:
    """A multi-chunk log, its full read, and per chunk (file order) what it holds."""

    def __init__(self, path):
        self.path = path
        self.data = path.read_bytes()
        self.full = read_clean(path)
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        topic = {cid: ch.topic for cid, ch in summary.channels.items()}
        footer_at = len(self.data) - 8 - 29  # the footer record: opcode, length, 8 + 8 + 4 bytes
        self.summary_start = struct.unpack_from("<Q", self.data, footer_at + 9)[0]
        self.chunks = []  # (offset, length, payload start, steps in it, reaches whose target it holds)
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            off, n = ci.chunk_start_offset, ci.chunk_length
            chunk = next(StreamReader(io.BytesIO(self.data[off:off + n]), skip_magic=True,
                                      emit_chunks=True).records)
            steps, targets = set(), set()
            for m in breakup_chunk(chunk, validate_crc=True):
                if not isinstance(m, Message):
                    continue
                body = json.loads(m.data)
                if topic[m.channel_id] in STEP_TOPICS:
                    steps.add((body["reach"], body["step"]))
                elif topic[m.channel_id] == "/reach/target":
                    targets.add(body["reach"])
            payload = off + CHUNK_HEAD + len(chunk.compression) + 8
            self.chunks.append((off, n, payload, steps, targets))
        assert len(self.chunks) >= 10
        self.metadata_offsets = [m.offset for m in summary.metadata_indexes]


def read_clean(path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return read_reach_log(path)


def flipped(layout, tmp_path, offset, bit=0):
    b = bytearray(layout.data)
    b[offset] ^= 1 << bit
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(b))
    return path


def read_damaged(path):
    """read_reach_log of a damaged file: (log, its single warning)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_reach_log(path)
    assert len(caught) == 1, [str(w.message) for w in caught]
    assert issubclass(caught[0].category, IncompleteLogWarning)
    assert str(caught[0].message).startswith(f"{path}: ")
    return log, caught[0]


def assert_kept_exactly(log, full, lost_steps=frozenset(), lost_target_reaches=frozenset()):
    """``log`` holds every step of ``full`` except ``lost_steps``, in order, with unchanged values."""
    keys = list(zip(full.steps["reach"], full.steps["step"]))
    expected = full.steps[[k not in lost_steps for k in keys]].reset_index(drop=True)
    assert len(log.steps) == len(expected)
    other = [c for c in expected.columns if c not in TARGET_COLUMNS]
    pd.testing.assert_frame_equal(log.steps[other], expected[other], check_exact=True)
    unknown = log.steps[TARGET_COLUMNS].isna().any(axis=1)
    assert set(log.steps.loc[unknown, "reach"]) <= set(lost_target_reaches)
    pd.testing.assert_frame_equal(log.steps.loc[~unknown, TARGET_COLUMNS],
                                  expected.loc[~unknown, TARGET_COLUMNS], check_exact=True)


def assert_strict_read_fails(path, *fragments):
    with pytest.raises(CorruptLogError) as err:
        list(iter_topic(path, "/arm/state"))
    message = str(err.value)
    assert message.startswith(f"{path}: ")
    for fragment in fragments:
        assert fragment in message, message
    return message


@pytest.fixture(scope="module")
def layout(tmp_path_factory):
    path = tmp_path_factory.mktemp("integrity") / "eval.mcap"
    write_log(path, make_reaches(5, 12, seed=4), chunk_size=2 * 1024)
    return Layout(path)


# --- byte flips ----------------------------------------------------------------------------
def test_byte_flips_in_chunk_payloads_lose_that_chunk_only(tmp_path, layout):
    """Flips inside a chunk's compressed payload: strict readers raise; salvage keeps every other chunk."""
    rng = np.random.default_rng(11)
    trials = [(int(k), int(rng.integers(8))) for k in rng.integers(0, len(layout.chunks), 16)]
    lost_seen = 0
    for k, bit in trials:
        off, n, payload, steps, targets = layout.chunks[k]
        at = int(rng.integers(payload, off + n))
        path = flipped(layout, tmp_path, at, bit)
        chunk_bytes = layout.data[payload:off + n]
        bad = bytearray(chunk_bytes)
        bad[at - payload] ^= 1 << bit
        try:  # does the flipped zstd frame still decode to the same records?
            same = zstandard.decompress(bytes(bad), 1 << 20) == zstandard.decompress(chunk_bytes, 1 << 20)
        except zstandard.ZstdError:
            same = False
        if same:  # only the data-section CRC notices
            assert_strict_read_fails(path, "data-section CRC mismatch")
            log, w = read_damaged(path)
            assert w.category is CorruptLogWarning
            assert_kept_exactly(log, layout.full)
            assert log.chunks_lost == []
            continue
        lost_seen += 1
        assert_strict_read_fails(path, f"chunk {k} at byte offset {off}")
        log, w = read_damaged(path)
        assert w.category is CorruptLogWarning
        assert re.search(rf"(CRC mismatch in chunk {k} at byte offset {off}|chunk {k} at byte offset {off} "
                         rf"cannot be decoded)", str(w.message))
        assert_kept_exactly(log, layout.full, steps, targets)
        assert log.recovered and log.bytes_lost == n and log.chunks_lost == [k]
        assert log.messages_lost_estimate > 0 and log.losses and f"chunk {k}" in log.losses[0]
    assert lost_seen >= 12


@pytest.mark.parametrize("what", ["crc", "opcode", "length", "compression length"])
def test_flips_in_a_chunk_header_lose_that_chunk_only(tmp_path, layout, what):
    k = 4
    off, _n, _payload, steps, targets = layout.chunks[k]
    at = {"crc": off + 9 + 24, "opcode": off, "length": off + 8, "compression length": off + 9 + 28}[what]
    path = flipped(layout, tmp_path, at, 3)
    assert_strict_read_fails(path)
    log, w = read_damaged(path)
    assert w.category is CorruptLogWarning
    assert f"chunk {k}" in str(w.message)
    if what == "crc":
        assert f"CRC mismatch in chunk {k} at byte offset {off}" in str(w.message)
    else:
        assert f"garbled record at byte offset {off}" in str(w.message)
    assert_kept_exactly(log, layout.full, steps, targets)
    assert log.chunks_lost == [k]


def test_flip_outside_the_chunks_keeps_everything_but_is_reported(tmp_path, layout):
    """A message index, a metadata value, the summary, the footer's magic: all data kept, a warning."""
    first_meta = layout.metadata_offsets[0]
    off, n = layout.chunks[2][:2]
    cases = {
        "message index": (off + n + 9 + 2 + 4 + 3, "data-section CRC mismatch"),  # an entry's log time
        "metadata": (first_meta + 40, "data-section CRC mismatch"),
        "summary": (layout.summary_start + 30, "CRC mismatch in the summary section"),
        "magic": (len(layout.data) - 2, "garbled trailing magic"),
    }
    for name, (at, fragment) in cases.items():
        path = flipped(layout, tmp_path, at, 1)
        assert_strict_read_fails(path, fragment)
        log, w = read_damaged(path)
        assert w.category is CorruptLogWarning and fragment in str(w.message), name
        assert_kept_exactly(log, layout.full)
        assert log.messages_lost_estimate == 0 and log.incomplete_reaches == []


def test_flip_in_a_truncated_file_resyncs_without_a_summary(tmp_path, layout):
    """No footer to guide: the next chunk is found by its CRC, and everything up to the cut is kept."""
    k = 3
    off, _n, _payload, steps, targets = layout.chunks[k]
    cut_chunk = layout.chunks[8]
    b = bytearray(layout.data[:cut_chunk[0] + 100])  # cut 100 bytes into chunk 8
    b[off] ^= 0x10  # chunk 3's opcode: a garbled record
    path = tmp_path / "cut.mcap"
    path.write_bytes(bytes(b))
    assert_strict_read_fails(path, f"garbled record at byte offset {off}", "truncated")
    log, w = read_damaged(path)
    assert w.category is CorruptLogWarning
    message = str(w.message)
    assert "chunks in them are unknown" in message and f"truncated at byte {len(b)}" in message
    later_steps = set().union(*(c[3] for c in layout.chunks[8:]))
    later_targets = set().union(*(c[4] for c in layout.chunks[8:]))
    assert_kept_exactly(log, layout.full, steps | later_steps, targets | later_targets)


@pytest.mark.slow
@pytest.mark.timeout(300)  # measured 24 s
def test_byte_flip_campaign_anywhere_in_the_file(tmp_path, layout):
    """One flipped bit anywhere after the magic: always detected, never more than one chunk lost."""
    rng = np.random.default_rng(2024)
    chunk_lost = 0
    for at in rng.integers(8, len(layout.data), 300):
        path = flipped(layout, tmp_path, int(at), int(rng.integers(8)))
        assert_strict_read_fails(path)
        log, w = read_damaged(path)
        assert w.category is CorruptLogWarning, str(w.message)
        assert len(log.chunks_lost) <= 1, log.losses
        for k in log.chunks_lost:
            assert f"chunk {k} " in str(w.message) or f"chunks {k}," in str(w.message)
        lost = [layout.chunks[k] for k in log.chunks_lost]
        assert_kept_exactly(log, layout.full, set().union(*(c[3] for c in lost)),
                            set().union(*(c[4] for c in lost)))
        chunk_lost += len(lost)
    assert chunk_lost >= 200  # most bytes are chunk payload (about 86 % of this file)


# --- truncations -------------------------------------------------------------------------
def test_truncations_name_the_file_and_keep_a_prefix(tmp_path, layout):
    rng = np.random.default_rng(5)
    first_end = layout.chunks[0][0] + layout.chunks[0][1]
    cuts = sorted({int(c) for c in rng.integers(0, len(layout.data), 14)} | {4, 8, first_end - 1})
    raised = warned = 0
    for cut in cuts:
        path = tmp_path / "cut.mcap"
        path.write_bytes(layout.data[:cut])
        if cut < 8:
            with pytest.raises(CorruptLogError, match=re.escape(f"{path}: not an MCAP file")):
                list(iter_topic(path, "/arm/state"))
            continue
        assert_strict_read_fails(path, "truncated")
        if cut < first_end:  # not one intact chunk: nothing usable
            with pytest.raises(CorruptLogError, match=re.escape(f"{path}: nothing usable")):
                read_reach_log(path)
            raised += 1
            continue
        log, w = read_damaged(path)
        warned += 1
        assert w.category is TruncatedLogWarning and "no valid MCAP footer" in str(w.message)
        n = len(log.steps)
        pd.testing.assert_frame_equal(log.steps, layout.full.steps.iloc[:n], check_exact=True)
    assert raised >= 1 and warned >= 8


def test_a_file_without_data_section_crc_still_reads_clean(tmp_path, layout):
    """Logs written before the data-section CRC was enabled (DataEnd CRC 0) are not flagged."""
    data_end = layout.summary_start - 13
    assert layout.data[data_end] == 0x0F
    b = bytearray(layout.data)
    b[data_end + 9:data_end + 13] = b"\0\0\0\0"
    path = tmp_path / "old.mcap"
    path.write_bytes(bytes(b))
    assert zlib.crc32(layout.data[:data_end]) == struct.unpack_from("<I", layout.data, data_end + 9)[0]
    log = read_clean(path)
    pd.testing.assert_frame_equal(log.steps, layout.full.steps, check_exact=True)
    assert len(list(iter_topic(path, "/reach/summary"))) == len(layout.full.reaches)


def test_recover_of_a_corrupt_file_keeps_the_intact_chunks(tmp_path, layout):
    k = 6
    off = layout.chunks[k][0]
    path = flipped(layout, tmp_path, off + 9 + 24, 0)  # chunk 6's CRC
    salvaged, _w = read_damaged(path)
    fixed = tmp_path / "fixed.mcap"
    kept = recover(path, fixed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = read_reach_log(fixed)
    assert not any(issubclass(w.category, (CorruptLogWarning, TruncatedLogWarning)) for w in caught)
    assert not again.recovered and kept > 0
    pd.testing.assert_frame_equal(again.steps, salvaged.steps, check_exact=True)
    assert f"CRC mismatch in chunk {k}" in again.metadata["armrepro.mcaplog.recovery"]["losses"]


# --- animation CLI -----------------------------------------------------------------------
def test_animation_creates_the_missing_out_directory(tmp_path, layout, capsys):
    out = tmp_path / "missing_dir" / "deeper" / "x.gif"
    animation_main([str(layout.path), "--out", str(out), "--every", "6", "--dpi", "20"])
    n = int(re.search(r"\((\d+) frames", capsys.readouterr().out).group(1))
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.n_frames == n > 0


def test_animation_errors_are_one_line(tmp_path, layout):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(SystemExit) as err:
        animation_main([str(layout.path), "--out", str(blocker / "x.gif")])
    assert err.value.code == 2  # argparse's error exit, its one-line message on stderr
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(layout.data[:layout.chunks[0][0] + 10])
    with pytest.raises(SystemExit) as err:
        animation_main([str(cut), "--out", str(tmp_path / "y.gif")])
    assert str(err.value.code).startswith(f"error: {cut}: nothing usable")
    assert not (tmp_path / "y.gif").exists()
