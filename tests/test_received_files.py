"""Received files that are damaged or planted: one line naming the file, and what is actually wrong
(issue 37, items 9 and 10). The runs are copies of the session's two smoke runs (``smoke_her_runs``)."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import pytest

from armrepro.__main__ import cli
from armrepro.cli.overrides import path_override
from armrepro.runs import layout
from armrepro.runs.done_record import BadDoneFile, read_done
from armrepro.stages.grid import split_finished
from armrepro.study.expand import expand_grid
from armrepro.study.spec import RunSpec
from armrepro.stages.inputs import BadInputError, check_final_state, load_checked_controller


@pytest.fixture()
def copied(smoke_her_runs: dict[str, Path], tmp_path: Path) -> tuple[Path, RunSpec]:
    """The DDPG-HER smoke run copied into this test's ``outputs/runs`` tree, and its grid entry there."""
    src = smoke_her_runs["ddpg"]
    dst = tmp_path / "outputs" / src.relative_to(src.parents[6])
    shutil.copytree(src, dst)
    (run,) = expand_grid("smoke", ["backend=sb3", path_override("out_root", tmp_path / "outputs/runs/smoke"),
                                   "algo=ddpg", "her=true", "strength=1.0", "seed=0"])
    assert run.run_dir == dst
    return dst, run


def _flip_byte(path: Path, at: int) -> None:
    data = bytearray(path.read_bytes())
    data[at] ^= 0xC0
    path.write_bytes(bytes(data))


# --- done.json -----------------------------------------------------------------------------------
@pytest.mark.parametrize("damage, words", [
    (lambda p: _flip_byte(p, 3), ("not UTF-8",)),
    (lambda p: p.write_text("{}"), ("lacks config_hash",)),
    (lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "steps": -5})),
     ("'steps' must be an integer >= 0",)),
    (lambda p: p.write_text(json.dumps({**json.loads(p.read_text()), "fraction_success": 7})), ("'fraction_success'",)),
    (lambda p: p.write_text('{"config_hash": '), ("not JSON",)),
    (lambda p: p.write_text("[1, 2]"), ("not a run record",)),
], ids=["flipped byte", "empty object", "negative steps", "fraction 7", "cut", "a list"])
def test_a_bad_done_json_makes_its_run_missing_with_the_reason(  # type: ignore[no-untyped-def]
        copied: tuple[Path, RunSpec], damage, words) -> None:
    run_dir, run = copied
    assert split_finished([run]).finished == [run]
    path = run_dir / layout.DONE_FILE
    damage(path)
    with pytest.raises(BadDoneFile) as err:
        read_done(path)
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)
    st = split_finished([run])
    assert not st.finished and not st.stale, st  # never "stale (hash None)"
    (reason,) = [why for _, why in st.missing]
    assert "done.json" in reason and all(w in reason for w in words), reason
    assert [(r, why) for r, why in st.bad_done] == [(run, str(err.value))]  # a bad input, the file named


def test_a_bad_done_json_stops_a_stage_in_one_line_or_is_a_counted_skip(copied: tuple[Path, RunSpec],
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Without a flag: one line naming the file, exit 1. --allow-bad-inputs: skipped, one line, counted as a bad
    input. --allow-partial alone: a missing run (as before)."""
    from armrepro.stages.common import skip_bad_done

    run_dir, run = copied
    path = run_dir / layout.DONE_FILE
    _flip_byte(path, 3)
    with pytest.raises(SystemExit) as exc:
        skip_bad_done("evaluate", split_finished([run]), allow_partial=False, allow_bad_inputs=False)
    msg = str(exc.value.code)
    assert msg.startswith(f"evaluate: {path}: not UTF-8 text (byte 3)") and "\n" not in msg, msg
    assert "--allow-bad-inputs" in msg
    st = split_finished([run])
    assert skip_bad_done("evaluate", st, allow_partial=True, allow_bad_inputs=False) == [] and len(st.missing) == 1
    st = split_finished([run])
    (bad,) = skip_bad_done("evaluate", st, allow_partial=False, allow_bad_inputs=True)
    assert bad == {"run": run.key.relpath, "file": path.as_posix(),
                   "reason": "not UTF-8 text (byte 3): a damaged done.json"}
    assert st.missing == [] and not st.finished
    assert capsys.readouterr().err.splitlines() == [f"evaluate: skipping {path}: not UTF-8 text (byte 3): a damaged "
                                                    "done.json (--allow-bad-inputs)"]


# --- config.yaml -----------------------------------------------------------------------------------
TAG = "!!python/object/apply:os.system ['touch planted']"


@pytest.mark.timeout(300)
def test_a_planted_config_yaml_is_one_line_in_export_and_replay(copied: tuple[Path, RunSpec], tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str],
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from armrepro.controllers.export import main as export_main
    from armrepro.controllers.replay import main as replay_main

    run_dir, _ = copied
    monkeypatch.chdir(tmp_path)
    cfg = run_dir / layout.CONFIG_FILE
    cfg.write_text(cfg.read_text().replace("\nseed: 0\n", f"\nseed: {TAG}\n"))
    assert TAG in cfg.read_text()
    for main, argv in ((export_main, ["--out", str(tmp_path / "x.onnx")]),
                       (replay_main, ["--reaches", "1", "--out", str(tmp_path / "r")])):
        with pytest.raises(SystemExit) as exc:
            main([str(run_dir), *argv])
        err = capsys.readouterr().err
        assert exc.value.code == 1 and err.count("\n") == 1 and "Traceback" not in err, err
        assert str(cfg) in err and "ConstructorError" in err, err
    assert not (tmp_path / "planted").exists() and not (tmp_path / "r").exists() and not (tmp_path / "x.onnx").exists()


def test_a_cut_config_yaml_is_reported_as_the_config_not_the_model(copied: tuple[Path, RunSpec]) -> None:
    run_dir, run = copied
    cfg = run_dir / layout.CONFIG_FILE
    cfg.write_text(cfg.read_text()[:400])
    with pytest.raises(BadInputError) as err:
        load_checked_controller(run)
    assert err.value.bad.file == cfg.as_posix() and "config" in err.value.bad.reason, err.value
    assert "cut short" in err.value.bad.reason and "model.zip" not in str(err.value)


# --- final_state/ -----------------------------------------------------------------------------------
class _Planted:
    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (print, ("planted code ran",))


@pytest.mark.parametrize("damage", ["cut", "planted", "dev-zero"])
def test_a_damaged_end_state_is_one_bad_input_naming_the_file(copied: tuple[Path, RunSpec], damage: str,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    run_dir, run = copied
    check_final_state(run)  # the trained run's state reads
    path = run_dir / layout.FINAL_STATE_DIR / "policy.pt"
    if damage == "cut":
        path.write_bytes(path.read_bytes()[:100])
    elif damage == "planted":
        path.write_bytes(pickle.dumps(_Planted()))
    else:
        path.unlink()
        path.symlink_to("/dev/zero")
    with pytest.raises(BadInputError) as err:
        check_final_state(run)
    assert err.value.bad.file == path.as_posix() and "cannot be read" in err.value.bad.reason, err.value
    if damage == "dev-zero":
        assert "a character device, not a regular file" in err.value.bad.reason
    assert "planted code ran" not in capsys.readouterr().out


# --- out_root that is a file ------------------------------------------------------------------------
@pytest.fixture
def _hydra_state(hydra_state: None) -> None:
    """The shared ``hydra_state`` fixture (conftest.py)."""


@pytest.mark.usefixtures("_hydra_state")
@pytest.mark.parametrize("flags, sub", [([], ""), ([], "/below"), (["-m"], "")], ids=["run", "below", "sweep"])
def test_out_root_that_is_a_file_is_one_line(flags: list[str], sub: str, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(SystemExit) as exc:
        cli([*flags, "profile=smoke", f"out_root={tmp_path / 'a_file'}{sub}"])
    err = capsys.readouterr().err
    assert exc.value.code == 1 and err.count("\n") == 1 and "config key 'out_root' must be a directory" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


# --- bounded reads: only regular files, of bounded size -------------------------------------------
def _declare_size(zip_path: Path, entry: str, size: int) -> None:
    """Patch the central directory's uncompressed size of ``entry`` (what zipfile believes it inflates to)."""
    import struct

    data = bytearray(zip_path.read_bytes())
    pos = data.find(b"PK\x01\x02")
    while pos >= 0:
        n = struct.unpack_from("<H", data, pos + 28)[0]
        if data[pos + 46:pos + 46 + n].decode() == entry:
            struct.pack_into("<I", data, pos + 24, size)
            zip_path.write_bytes(bytes(data))
            return
        pos = data.find(b"PK\x01\x02", pos + 4)
    raise AssertionError(f"{entry} not in {zip_path}")


def test_a_policy_that_inflates_beyond_its_cap_is_refused_before_decompression(copied: tuple[Path, RunSpec]) -> None:
    import tracemalloc

    from armrepro.storage.model_zip import POLICY_MAX_BYTES, ControllerLoadError, read_model_zip

    run_dir, run = copied
    path = run_dir / layout.MODEL_FILE
    read_model_zip(path)  # the trained model reads
    _declare_size(path, "policy.pth", 3 << 30)  # 3 GiB
    tracemalloc.start()
    try:
        with pytest.raises(ControllerLoadError, match=r"policy.pth entry inflates to 3072 MiB, more than the 512 MiB"):
            read_model_zip(path)
        assert tracemalloc.get_traced_memory()[1] < 50e6
    finally:
        tracemalloc.stop()
    assert POLICY_MAX_BYTES == 512 << 20
    with pytest.raises(BadInputError, match="model.zip"):
        load_checked_controller(run)


@pytest.mark.parametrize("name", [layout.DONE_FILE, layout.MODEL_FILE, layout.CONFIG_FILE])
def test_a_received_file_linked_to_dev_zero_is_refused_unread(copied: tuple[Path, RunSpec], name: str) -> None:
    from armrepro.storage.model_zip import ControllerLoadError, read_model_zip
    from armrepro.runs.config_file import RunConfigError, read_run_config

    run_dir, run = copied
    path = run_dir / name
    path.unlink()
    path.symlink_to("/dev/zero")
    reader, error = {layout.DONE_FILE: (read_done, BadDoneFile),
                     layout.MODEL_FILE: (read_model_zip, ControllerLoadError),
                     layout.CONFIG_FILE: (read_run_config, RunConfigError)}[name]
    with pytest.raises(error, match=rf"{path}: a character device, not a regular file"):
        reader(path)


def test_an_oversized_done_json_or_config_is_refused_unread(copied: tuple[Path, RunSpec]) -> None:
    from armrepro.runs.config_file import RunConfigError, read_run_config

    run_dir, run = copied
    for name, reader, error in ((layout.DONE_FILE, read_done, BadDoneFile),
                                (layout.CONFIG_FILE, read_run_config, RunConfigError)):
        path = run_dir / name
        with path.open("a") as f:
            f.write(" " * (2 << 20))
        with pytest.raises(error, match=r"2.0 MiB, more than the 1.0 MiB"):
            reader(path)
    (reason,) = [why for _, why in split_finished([run]).missing]
    assert "more than the 1.0 MiB a done.json can be" in reason


@pytest.mark.timeout(300)
def test_export_and_replay_describe_a_run_with_a_damaged_done_json(copied: tuple[Path, RunSpec], tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """They only describe the run from done.json: a damaged one is described as unfinished, not a traceback."""
    pytest.importorskip("onnxruntime")
    from armrepro.controllers.export import export_actor
    from armrepro.controllers.replay import main

    run_dir, _ = copied
    _flip_byte(run_dir / layout.DONE_FILE, 3)
    res = export_actor(run_dir, tmp_path / "a.onnx", check=4)
    assert res.sidecar["run"]["finished"] is False and res.sidecar["run"]["steps"] is None
    main([str(run_dir), "--reaches", "1", "--no-gif", "--out", str(tmp_path / "r")])
    assert "wrote" in capsys.readouterr().out and (tmp_path / "r" / "replay.mcap").is_file()


def _claim_chunk_size(path: Path, size: int) -> None:
    """Set the first Chunk record's declared uncompressed size (what a decompressor would allocate)."""
    import struct

    data = bytearray(path.read_bytes())
    pos = 8  # after the magic: records of opcode (1 byte), length (uint64 LE), content
    while pos < len(data):
        opcode, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if opcode == 0x06:  # Chunk: start time, end time, then the uncompressed size
            struct.pack_into("<Q", data, pos + 9 + 16, size)
            path.write_bytes(bytes(data))
            return
        pos += 9 + length
    raise AssertionError(f"{path}: no chunk record")


def test_an_mcap_log_is_read_only_as_a_bounded_regular_file(copied: tuple[Path, RunSpec],
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    from armrepro.logs import scan as mcap_scan
    from armrepro.logs.complete import IncompleteLogError, read_complete_log
    from armrepro.logs.scan import CorruptLogError

    run_dir, _ = copied
    log = run_dir / layout.EVAL_LOG_FILE
    read_complete_log(log)
    _claim_chunk_size(log, 1 << 40)  # a 1 TiB chunk: a loss, never decompressed
    calls: list[int] = []
    real = mcap_scan.breakup_chunk
    monkeypatch.setattr(mcap_scan, "breakup_chunk", lambda c, **kw: calls.append(c.uncompressed_size) or real(c, **kw))
    with pytest.raises((IncompleteLogError, CorruptLogError),
                       match="declares 1048576 MiB uncompressed, more than the 64 MiB"):
        read_complete_log(log)
    assert 1 << 40 not in calls
    log.unlink()
    log.symlink_to("/dev/zero")
    with pytest.raises((IncompleteLogError, CorruptLogError), match="a character device, not a regular file"):
        read_complete_log(log)
