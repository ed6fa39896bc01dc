"""MCAP reach logs: round trip, determinism, atomic close, truncation/recovery, Foxglove scene."""

import json
import math
import re
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from armrepro.arm.kinematics import elbow_position, endpoint
from armrepro.arm.params import MUSCLE_NAMES, ArmParams
from armrepro.logs import (
    REACH_COLUMNS,
    REACH_GAP_NS,
    STEP_COLUMNS,
    IncompleteLogWarning,
    ReachLogWriter,
    TruncatedLogWarning,
    frame_transforms_schema,
    iter_topic,
    read_reach_log,
    recover,
    scene_update_schema,
)

P = ArmParams()
DT = 0.02
RADIUS = 0.075
META = {"config": {"algo": "td3", "her": "true", "seed": "3"}, "versions": {"numpy": np.__version__}}


def make_reaches(n_reaches=4, n_steps=12, seed=0):
    """Synthetic reaches: (list of add_step kwargs, end_reach kwargs) per reach."""
    rng = np.random.default_rng(seed)
    reaches = []
    for r in range(n_reaches):
        q0, tq = rng.uniform(0.2, 1.4, 2), rng.uniform(0.2, 1.4, 2)
        txy = endpoint(P, tq)
        success = r % 2 == 0
        steps = []
        for s in range(n_steps):
            q = q0 + (tq - q0) * (s + 1) / n_steps
            hand = endpoint(P, q)
            steps.append(dict(
                reach=r, step=s, t=(s + 1) * DT, q=q, dq=rng.normal(size=2),
                excitation=rng.uniform(size=6), activation=rng.uniform(size=6), hand=hand,
                target_q=tq, target_xy=txy, radius=RADIUS,
                in_target=bool(np.linalg.norm(hand - txy) < RADIUS)))
        end = dict(reach=r, success=success, time_to_target=(0.1 + 0.02 * r) if success else None,
                   start_q=q0, target_q=tq, target_xy=txy, radius=RADIUS, n_steps=n_steps)
        reaches.append((steps, end))
    return reaches


def write_log(path, reaches, metadata=META, **kwargs):
    with ReachLogWriter(path, metadata=metadata, **kwargs) as w:
        for steps, end in reaches:
            for st in steps:
                w.add_step(**st)
            w.end_reach(**end)
    return path


def expected_steps(reaches):
    rows = []
    for steps, _end in reaches:
        for st in steps:
            row = {"reach": st["reach"], "step": st["step"], "t": st["t"],
                   "q1": st["q"][0], "q2": st["q"][1], "dq1": st["dq"][0], "dq2": st["dq"][1],
                   "hand_x": st["hand"][0], "hand_y": st["hand"][1], "in_target": st["in_target"]}
            row.update({f"exc_{m}": st["excitation"][i] for i, m in enumerate(MUSCLE_NAMES)})
            row.update({f"act_{m}": st["activation"][i] for i, m in enumerate(MUSCLE_NAMES)})
            row.update({"target_q1": st["target_q"][0], "target_q2": st["target_q"][1],
                        "target_x": st["target_xy"][0], "target_y": st["target_xy"][1],
                        "radius": st["radius"]})
            rows.append(row)
    return pd.DataFrame(rows, columns=list(STEP_COLUMNS)).astype(
        {"reach": "int64", "step": "int64", "in_target": "bool"})


def expected_reaches(reaches):
    rows = [{"reach": e["reach"], "success": e["success"],
             "time_to_target": np.nan if e["time_to_target"] is None else e["time_to_target"],
             "start_q1": e["start_q"][0], "start_q2": e["start_q"][1],
             "target_q1": e["target_q"][0], "target_q2": e["target_q"][1],
             "target_x": e["target_xy"][0], "target_y": e["target_xy"][1],
             "radius": e["radius"], "n_steps": e["n_steps"]} for _s, e in reaches]
    return pd.DataFrame(rows, columns=list(REACH_COLUMNS)).astype(
        {"reach": "int64", "success": "bool", "n_steps": "int64", "time_to_target": "float64"})


def read_clean(path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete file reads without any warning
        return read_reach_log(path)


# --- round trip --------------------------------------------------------------------------
def test_round_trip_values_and_dtypes(tmp_path):
    reaches = make_reaches()
    reaches[1][0][3]["dq"] = np.array([np.nan, 1.0])  # non-finite -> null -> NaN
    log = read_clean(write_log(tmp_path / "eval.mcap", reaches))
    assert not log.recovered and log.bytes_lost == 0 and log.incomplete_reaches == []
    assert list(log.steps.columns) == list(STEP_COLUMNS)
    pd.testing.assert_frame_equal(log.steps, expected_steps(reaches), check_exact=True)
    pd.testing.assert_frame_equal(log.reaches, expected_reaches(reaches), check_exact=True)
    assert log.steps["reach"].dtype == np.int64 and log.steps["in_target"].dtype == bool
    assert log.steps["q1"].dtype == np.float64 and log.reaches["success"].dtype == bool
    assert log.reaches["n_steps"].dtype == np.int64
    failed = log.reaches[~log.reaches["success"]]
    assert len(failed) == 2 and failed["time_to_target"].isna().all()
    assert log.reaches.loc[log.reaches["success"], "time_to_target"].notna().all()
    assert math.isnan(log.steps.loc[(log.steps.reach == 1) & (log.steps.step == 3), "dq1"].item())


def test_metadata_round_trip(tmp_path):
    log = read_clean(write_log(tmp_path / "eval.mcap", make_reaches(1, 3)))
    for name, record in META.items():
        assert log.metadata[name] == record
    fmt = log.metadata["armrepro.mcaplog"]
    assert float(fmt["upper_arm_length"]) == P.upper_arm_length
    assert fmt["muscles"].split(",") == list(MUSCLE_NAMES)


def test_metadata_must_be_str_to_str(tmp_path):
    with pytest.raises(TypeError, match="seed"):
        ReachLogWriter(tmp_path / "x.mcap", metadata={"config": {"seed": 3}})
    assert not (tmp_path / "x.mcap.part").exists()


def test_empty_log(tmp_path):
    log = read_clean(write_log(tmp_path / "empty.mcap", []))
    assert log.steps.empty and log.reaches.empty
    assert list(log.steps.columns) == list(STEP_COLUMNS) and log.steps["reach"].dtype == np.int64


def test_target_change_within_a_reach_is_joined_per_step(tmp_path):
    steps, end = make_reaches(1, 6)[0]
    for st in steps[3:]:
        st["radius"] = 0.025
        st["target_xy"] = st["target_xy"] + 0.01
    log = read_clean(write_log(tmp_path / "t.mcap", [(steps, end)]))
    pd.testing.assert_frame_equal(log.steps, expected_steps([(steps, end)]), check_exact=True)
    targets = [m for _t, m in iter_topic(tmp_path / "t.mcap", "/reach/target")]
    assert [m["step"] for m in targets] == [0, 3]


def test_reach_without_steps(tmp_path):
    _steps, end = make_reaches(1, 2)[0]
    log = read_clean(write_log(tmp_path / "z.mcap", [([], dict(end, n_steps=0))]))
    assert log.steps.empty and log.reaches["n_steps"].tolist() == [0]


# --- determinism and time base -----------------------------------------------------------
def test_identical_inputs_give_identical_bytes(tmp_path):
    reaches = make_reaches()
    a = write_log(tmp_path / "a.mcap", reaches).read_bytes()
    b = write_log(tmp_path / "b.mcap", reaches).read_bytes()
    assert a == b
    c = write_log(tmp_path / "c.mcap", make_reaches(seed=1)).read_bytes()
    assert a != c


def test_log_time_is_a_running_sim_clock(tmp_path):
    path = write_log(tmp_path / "eval.mcap", make_reaches(3, 5))
    times = [(m["reach"], m["step"], t) for t, m in iter_topic(path, "/arm/state")]
    offset = 0
    for r in range(3):
        mine = [(s, t) for rr, s, t in times if rr == r]
        assert [t for _s, t in mine] == [offset + round((s + 1) * DT * 1e9) for s, _t in mine]
        offset = mine[-1][1] + REACH_GAP_NS
    summaries = [(t, m["reach"]) for t, m in iter_topic(path, "/reach/summary")]
    assert summaries[0][0] == max(t for rr, _s, t in times if rr == 0)


# --- atomic close, aborts ----------------------------------------------------------------
def test_final_path_only_after_close(tmp_path):
    path = tmp_path / "eval.mcap"
    w = ReachLogWriter(path, metadata=META)
    for steps, end in make_reaches(2, 4):
        for st in steps:
            w.add_step(**st)
        w.end_reach(**end)
    assert (tmp_path / "eval.mcap.part").exists() and not path.exists()
    assert w.close() == path
    assert path.exists() and not (tmp_path / "eval.mcap.part").exists()
    assert w.close() == path  # idempotent
    with pytest.raises(RuntimeError):
        w.add_step(**make_reaches(1, 1)[0][0][0])


def test_exception_in_with_leaves_no_final_file(tmp_path):
    path = tmp_path / "eval.mcap"
    reaches = make_reaches(3, 5)
    with pytest.raises(KeyError):
        with ReachLogWriter(path, metadata=META) as w:
            steps, end = reaches[0]
            for st in steps:
                w.add_step(**st)
            w.end_reach(**end)
            for st in reaches[1][0][:2]:
                w.add_step(**st)
            raise KeyError("boom")
    assert not path.exists()
    part = tmp_path / "eval.mcap.part"
    assert part.exists()
    with pytest.warns(IncompleteLogWarning, match=r"aborted \(KeyError: 'boom'\).*\[1\]"):
        log = read_reach_log(part)  # finished on abort: a valid (indexed) MCAP file
    assert not log.recovered and log.incomplete_reaches == [1]
    assert len(log.steps) == 7 and log.reaches["reach"].tolist() == [0]
    with pytest.raises(FileNotFoundError, match="eval.mcap.part"):
        read_reach_log(path)


def test_writer_rejects_inconsistent_calls(tmp_path):
    (steps, end), (steps2, _end2) = make_reaches(2, 3)
    with ReachLogWriter(tmp_path / "x.mcap") as w:
        w.add_step(**steps[0])
        with pytest.raises(ValueError, match="does not follow"):
            w.add_step(**steps[0])
        with pytest.raises(ValueError, match="still open"):
            w.add_step(**steps2[0])
        with pytest.raises(ValueError, match="excitation needs 6"):
            w.add_step(**dict(steps[1], excitation=np.zeros(5)))
        with pytest.raises(ValueError, match="time_to_target"):
            w.end_reach(**dict(end, success=False, time_to_target=0.3))
        w.end_reach(**end)
        with pytest.raises(ValueError, match="already logged"):
            w.add_step(**steps[1])


# --- truncation and recovery -------------------------------------------------------------
@pytest.fixture(scope="module")
def chunked_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("trunc") / "eval.mcap"
    reaches = make_reaches(12, 20, seed=5)
    write_log(path, reaches, chunk_size=8 * 1024)
    with open(path, "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) >= 10
    return path, read_clean(path)


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.85])  # all inside the data section (~89 % here)
def test_truncated_file_reads_a_prefix_with_a_warning(tmp_path, chunked_log, fraction):
    path, full = chunked_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    with pytest.warns(TruncatedLogWarning, match=r"bytes after the last complete record") as rec:
        log = read_reach_log(cut)
    message = str(rec[0].message)
    assert "no /reach/summary" in message and "messages" in message and "steps lost" in message
    assert log.recovered and log.bytes_lost > 0
    # the estimate: the unreadable bytes at the message density of the kept chunks (ReachLog docstring)
    kept = int(re.search(r"complete chunks = (\d+) messages", message).group(1))
    with open(path, "rb") as f:
        first_chunk = min(c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes)
    good_end = cut.stat().st_size - log.bytes_lost
    assert log.messages_lost_estimate == round(log.bytes_lost * kept / (good_end - first_chunk))
    assert f"~{log.messages_lost_estimate} messages" in message
    n = len(log.steps)
    assert 0 < n < len(full.steps)
    pd.testing.assert_frame_equal(log.steps, full.steps.iloc[:n], check_exact=True)
    pd.testing.assert_frame_equal(log.reaches, full.reaches.iloc[: len(log.reaches)], check_exact=True)
    assert log.metadata["config"] == META["config"]
    assert set(log.incomplete_reaches) <= {int(log.steps["reach"].iat[-1])}

    fixed = tmp_path / "fixed.mcap"
    kept = recover(cut, fixed)
    assert kept > 0
    if log.incomplete_reaches:  # the salvaged file is valid, but still says what is missing
        with pytest.warns(IncompleteLogWarning, match=r"salvaged by recover\(\) from cut.mcap") as rec:
            again = read_reach_log(fixed)
        assert not any(isinstance(w.message, TruncatedLogWarning) for w in rec)
    else:
        again = read_clean(fixed)
    assert not again.recovered and again.incomplete_reaches == log.incomplete_reaches
    pd.testing.assert_frame_equal(again.steps, log.steps, check_exact=True)
    pd.testing.assert_frame_equal(again.reaches, log.reaches, check_exact=True)
    assert again.metadata["config"] == META["config"]
    assert again.metadata["armrepro.mcaplog.recovery"]["messages_kept"] == str(kept)
    with open(fixed, "rb") as f:  # the recovered file validates: index, CRCs, counts
        r = make_reader(f, validate_crcs=True)
        assert sum(1 for _ in r.iter_messages()) == r.get_summary().statistics.message_count == kept


def test_cut_inside_the_summary_section_loses_no_message(tmp_path, chunked_log):
    path, full = chunked_log
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-100])
    with pytest.warns(TruncatedLogWarning, match=r"~0 messages"):
        log = read_reach_log(cut)
    assert log.recovered and log.bytes_lost > 0 and log.messages_lost_estimate == 0
    assert log.incomplete_reaches == []
    pd.testing.assert_frame_equal(log.steps, full.steps, check_exact=True)
    pd.testing.assert_frame_equal(log.reaches, full.reaches, check_exact=True)


def test_recover_of_a_complete_file_keeps_everything(tmp_path, chunked_log):
    path, full = chunked_log
    with open(path, "rb") as f:
        total = make_reader(f).get_summary().statistics.message_count
    assert recover(path, tmp_path / "copy.mcap") == total
    log = read_clean(tmp_path / "copy.mcap")
    pd.testing.assert_frame_equal(log.steps, full.steps, check_exact=True)


def test_not_an_mcap_file(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_text("reach,step\n0,0\n")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_reach_log(bad)


@pytest.mark.slow
@pytest.mark.timeout(60)  # measured 4.1 s
def test_killed_writer_leaves_a_readable_part(tmp_path):
    path = tmp_path / "eval.mcap"
    script = f"""
import os, sys
sys.path.insert(0, {str(__file__.rsplit('/', 1)[0])!r})
from test_mcaplog import make_reaches
from armrepro.logs import ReachLogWriter
w = ReachLogWriter({str(path)!r}, chunk_size=32 * 1024)
reaches = make_reaches(10, 20, seed=2)
for steps, end in reaches[:9]:
    for st in steps:
        w.add_step(**st)
    w.end_reach(**end)
for st in reaches[9][0][:10]:   # killed in the middle of reach 9
    w.add_step(**st)
w._file.flush()
os._exit(0)   # killed before close(): no summary, no footer, no rename
"""
    subprocess.run([sys.executable, "-c", script], check=True, timeout=60)
    assert not path.exists()
    with pytest.warns(TruncatedLogWarning, match="no valid MCAP footer"):
        log = read_reach_log(tmp_path / "eval.mcap.part")
    expected = expected_steps(make_reaches(10, 20, seed=2)).iloc[:190]  # what was logged
    assert 100 < len(log.steps) < len(expected)  # the chunk still in memory is lost
    pd.testing.assert_frame_equal(log.steps, expected.iloc[: len(log.steps)], check_exact=True)
    assert len(log.reaches) <= 9 and log.recovered


# --- Foxglove scene ----------------------------------------------------------------------
def _validate(value, schema, root):
    """Tiny JSON Schema check: $ref, type, enum, minimum/maximum, properties, required, items."""
    if "$ref" in schema:
        schema = root["$defs"][schema["$ref"].rsplit("/", 1)[1]]
    types = schema.get("type")
    if types is not None:
        kinds = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}
        ok = False
        for kind in [types] if isinstance(types, str) else types:
            if kind == "number":
                ok |= isinstance(value, (int, float)) and not isinstance(value, bool)
            elif kind == "integer":
                ok |= isinstance(value, int) and not isinstance(value, bool)
            else:
                ok |= isinstance(value, kinds[kind])
        assert ok, f"{value!r} is not {types}"
    if "enum" in schema:
        assert value in schema["enum"]
    if "minimum" in schema:
        assert value >= schema["minimum"]
    if "maximum" in schema:
        assert value <= schema["maximum"]
    if isinstance(value, dict):
        for key in schema.get("required", []):
            assert key in value, f"missing {key}"
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                _validate(value[key], sub, root)
    if isinstance(value, list) and "items" in schema:
        for item in value:
            _validate(item, schema["items"], root)


def test_scene_channel_draws_the_arm_target_and_path(tmp_path):
    reaches = make_reaches(2, 6)
    path = write_log(tmp_path / "eval.mcap", reaches)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    assert by_topic["/arm/scene"].name == "foxglove.SceneUpdate"
    assert by_topic["/arm/scene"].encoding == "jsonschema"
    assert by_topic["/tf"].name == "foxglove.FrameTransforms"
    assert json.loads(by_topic["/arm/scene"].data)["type"] == "object"
    assert {ch.message_encoding for ch in summary.channels.values()} == {"json"}

    all_steps = [st for steps, _e in reaches for st in steps]
    scenes = list(iter_topic(path, "/arm/scene"))
    assert len(scenes) == len(all_steps)
    schema = scene_update_schema()
    for (log_time, msg), st in zip(scenes, all_steps):
        _validate(msg, schema, schema)
        ents = {e["id"]: e for e in msg["entities"]}
        assert set(ents) == {"arm", "target", "hand_path"}
        arm = ents["arm"]
        assert arm["frame_id"] == "world"
        assert arm["timestamp"] == {"sec": log_time // 10**9, "nsec": log_time % 10**9}
        (line,) = arm["lines"]
        assert line["type"] == 0  # LINE_STRIP
        pts = np.array([[p["x"], p["y"]] for p in line["points"]])
        q = st["q"]
        np.testing.assert_allclose(pts[0], [0.0, 0.0], atol=1e-6)
        np.testing.assert_allclose(pts[1], P.upper_arm_length * np.array([np.cos(q[0]), np.sin(q[0])]),
                                   atol=1e-6)
        np.testing.assert_allclose(pts[1], elbow_position(P, q), atol=1e-6)
        np.testing.assert_allclose(pts[2], endpoint(P, q), atol=1e-6)
        (cyl,) = ents["target"]["cylinders"]
        assert cyl["size"]["x"] == pytest.approx(2 * st["radius"]) and cyl["size"]["z"] < 0.01
        np.testing.assert_allclose([cyl["pose"]["position"]["x"], cyl["pose"]["position"]["y"]],
                                   st["target_xy"], atol=1e-6)
        (trail,) = ents["hand_path"]["lines"]
        assert trail["type"] == 0 and len(trail["points"]) == st["step"] + 1
        np.testing.assert_allclose([trail["points"][-1]["x"], trail["points"][-1]["y"]], st["hand"],
                                   atol=1e-6)

    tf_schema = frame_transforms_schema()
    for (_t, msg), st in zip(iter_topic(path, "/tf"), all_steps):
        _validate(msg, tf_schema, tf_schema)
        rot = msg["transforms"][0]["rotation"]
        assert rot["z"] == pytest.approx(math.sin(st["q"][0] / 2)) and rot["w"] == pytest.approx(
            math.cos(st["q"][0] / 2))


def test_numeric_channels_carry_one_field_per_muscle(tmp_path):
    path = write_log(tmp_path / "eval.mcap", make_reaches(1, 2))
    (_t, msg), _ = list(iter_topic(path, "/muscle/activation"))
    assert list(msg) == ["reach", "step", *MUSCLE_NAMES]
    (_t, state), _ = list(iter_topic(path, "/arm/state"))
    assert list(state) == ["reach", "step", "t", "q1", "q2", "dq1", "dq2", "hand_x", "hand_y", "in_target"]


def test_transforms_can_be_left_out(tmp_path):
    path = write_log(tmp_path / "eval.mcap", make_reaches(1, 2), transforms=False)
    with open(path, "rb") as f:
        topics = {ch.topic for ch in make_reader(f).get_summary().channels.values()}
    assert "/tf" not in topics and "/arm/scene" in topics
