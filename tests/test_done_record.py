"""A run's done.json: one typed record, written by one writer and read back by one reader, unchanged (issue 35)."""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path

import pytest

from armrepro.runs.done_record import (
    KINDS,
    OPTIONAL,
    REQUIRED,
    BadDoneFile,
    DoneRecord,
    read_done,
    read_done_or_none,
    write_done,
)

#: The keys the driver wrote before the record existed, in its order (the stages and published runs read them).
WRITTEN_KEYS = ["config_hash", "code_fingerprint", "code", "run", "condition", "steps", "fraction_success",
                "ttt_median", "trained", "wall_s", "cpu_s", "peak_rss_mb", "versions", "backend", "n_seeds_batched",
                "condition_wall_s", "condition_cpu_s", "condition_peak_rss_mb"]


def _record(**kw: object) -> DoneRecord:
    base = dict(config_hash="0123456789abcdef", code_fingerprint="fedcba9876543210",
                code={"id": "fedcba9876543210", "sources": "aaaa", "libraries": {"numpy": "2.0"}},
                run="algo=td3/her=True/strength=1.0/seed=0", condition="TD3-HER", steps=400, fraction_success=0.5,
                ttt_median=0.42, trained=True, wall_s=12.5, cpu_s=11.0, peak_rss_mb=300.0,
                versions={"python": "3.12", "backend": "sb3"}, backend="sb3", n_seeds_batched=1,
                condition_wall_s=12.5, condition_cpu_s=11.0, condition_peak_rss_mb=300.0)
    return DoneRecord(**{**base, **kw})  # type: ignore[arg-type]


def test_the_record_holds_exactly_the_keys_the_driver_wrote() -> None:
    assert [f.name for f in fields(DoneRecord) if f.name != "extra"] == WRITTEN_KEYS
    assert list(KINDS) == WRITTEN_KEYS and list(REQUIRED) == ["config_hash"] and list(OPTIONAL) == WRITTEN_KEYS[1:]


def test_written_and_read_back_unchanged(tmp_path: Path) -> None:
    rec = _record()
    path = tmp_path / "done.json"
    write_done(path, rec)
    text = path.read_text()
    # the bytes of the plain-dict writer it replaces: json.dumps(the dict, indent=2), keys in the driver's order
    assert text == json.dumps({k: getattr(rec, k) for k in WRITTEN_KEYS}, indent=2)
    assert list(json.loads(text)) == WRITTEN_KEYS
    back = read_done(path)
    assert back == rec and back.as_dict() == json.loads(text) and back.to_json() == text
    assert isinstance(back, DoneRecord) and back.steps == 400 and back.fraction_success == 0.5
    # the mapping view reads as the file does
    assert back["steps"] == 400 and back.get("backend", "x") == "sb3" and "trained" in back and "nope" not in back
    assert {**back, "stale": True}["config_hash"] == rec.config_hash
    assert not list(tmp_path.glob("*.tmp"))  # atomic: the temp file was renamed


def test_nan_time_to_target_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "done.json"
    write_done(path, _record(ttt_median=math.nan, fraction_success=0.0, trained=False))
    assert '"ttt_median": NaN' in path.read_text()
    back = read_done(path)
    assert math.isnan(back.ttt_median) and back.to_json() == path.read_text()


def test_an_older_record_and_a_newer_one_are_read(tmp_path: Path) -> None:
    path = tmp_path / "done.json"
    path.write_text(json.dumps({"config_hash": "abc", "code_fingerprint": "def"}))  # an older version wrote less
    old = read_done(path)
    assert old.steps is None and dict(old) == {"config_hash": "abc", "code_fingerprint": "def"}
    path.write_text(json.dumps({**_record().as_dict(), "new_key": [1, 2]}, indent=2))  # a newer one more: kept, after
    new = read_done(path)
    assert new.extra == {"new_key": [1, 2]} and list(new)[-1] == "new_key" and new.to_json() == path.read_text()


@pytest.mark.parametrize("text, words", [
    ("{}", "lacks config_hash"),
    ('{"config_hash": "a", "steps": -1}', "'steps' must be an integer >= 0"),
    ('{"config_hash": "a", "fraction_success": 2}', "'fraction_success' must be a number in [0, 1]"),
    ('{"config_hash": "a", "trained": 1}', "'trained' must be true or false"),
    ('{"config_hash": ""}', "'config_hash' must be a non-empty string"),
    ("[1]", "not a run record"),
    ('{"config_hash": ', "not JSON"),
])
def test_the_reader_keeps_its_one_line_errors(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "done.json"
    path.write_text(text)
    with pytest.raises(BadDoneFile) as err:
        read_done(path)
    assert str(err.value).startswith(f"{path}: ") and words in str(err.value) and "\n" not in str(err.value)
    assert read_done_or_none(path) is None  # the driver trains such a run again
    assert read_done_or_none(tmp_path / "absent.json") is None


def test_a_record_with_a_bad_value_is_refused_on_reading_not_silently_written(tmp_path: Path) -> None:
    path = tmp_path / "done.json"
    write_done(path, replace(_record(), steps=-3))
    with pytest.raises(BadDoneFile, match="'steps' must be an integer >= 0"):
        read_done(path)


@pytest.mark.timeout(900)
def test_a_trained_run_writes_the_record(smoke_her_runs: dict[str, Path]) -> None:
    """The driver's done.json of a smoke run: the driver's keys in its order, read back as the same record."""
    for run in smoke_her_runs.values():
        path = run / "done.json"
        text = path.read_text()
        assert list(json.loads(text)) == WRITTEN_KEYS
        rec = read_done(path)
        assert rec.to_json() == text and rec.condition.endswith("-HER") and rec.steps == 400
