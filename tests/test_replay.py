"""Replay of a trained controller: MCAP with N reaches, table == log, GIF frames, argument errors."""

from __future__ import annotations

import contextlib
import io
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from armrepro.controllers.animation import REACH_END_PAUSE_MS, frame_rows
from armrepro.controllers.replay import GIF_FILE, MCAP_FILE, REPLAY_METADATA, main, replay
from armrepro.logs import TOPICS, read_reach_log
from armrepro.runs import layout

N_REACHES = 3
STEPS_PER_REACH = 51  # t = 0 sample + 50 control steps of a 1 s reach


@pytest.fixture(scope="module")
def run(smoke_her_runs: dict[str, Path]) -> Path:
    return smoke_her_runs["ddpg"]


@pytest.fixture(scope="module")
def replayed(run: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("replay")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main([str(run), "--reaches", str(N_REACHES), "--radius", "0.3", "--replay-strength", "0.8",
              "--out", str(out), "--replay-seed", "7"])
    return out, buf.getvalue()


def parse_table(text: str) -> list[dict[str, str]]:
    """Rows of the markdown table printed by the CLI."""
    lines = [ln for ln in text.splitlines() if ln.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    return [dict(zip(header, (c.strip() for c in ln.strip("|").split("|")))) for ln in lines[2:]]


def test_mcap_has_the_reaches(replayed: tuple[Path, str]) -> None:
    out, _ = replayed
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete log: no truncation / incomplete-reach warning
        log = read_reach_log(out / MCAP_FILE)
    assert not log.recovered and log.incomplete_reaches == []
    assert log.reaches["reach"].tolist() == list(range(N_REACHES))
    assert len(log.steps) == N_REACHES * STEPS_PER_REACH
    assert (log.steps.groupby("reach").size() == STEPS_PER_REACH).all()
    assert np.allclose(log.reaches["radius"], 0.3) and np.allclose(log.steps["radius"], 0.3)
    meta = log.metadata[REPLAY_METADATA]
    assert meta["strength"] == "0.8" and meta["seed"] == "7" and meta["n_reaches"] == str(N_REACHES)
    assert meta["controller"] == "torch:model.zip" and meta["trained_strength"] == "1.0"
    from mcap.reader import make_reader

    with open(out / MCAP_FILE, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert topics == set(TOPICS)  # the evaluation log's channels, /arm/scene and /tf included


def test_printed_table_matches_the_log(replayed: tuple[Path, str]) -> None:
    out, text = replayed
    log = read_reach_log(out / MCAP_FILE)
    rows = parse_table(text)
    assert [int(r["reach"]) for r in rows] == log.reaches["reach"].tolist()
    assert [r["success"] == "yes" for r in rows] == log.reaches["success"].tolist()
    for r, (ok, ttt) in zip(rows, log.reaches[["success", "time_to_target"]].itertuples(index=False)):
        assert r["time to target [s]"] == (f"{ttt:.2f}" if ok else "-")
    assert f"({int(log.reaches['success'].sum())}/{N_REACHES})" in text
    assert "strength 0.8" in text and "radius 30 cm" in text


def test_gif_frames(replayed: tuple[Path, str]) -> None:
    out, _ = replayed
    log = read_reach_log(out / MCAP_FILE)
    expected = len(frame_rows(log.steps, every=2))
    assert expected == N_REACHES * 26  # steps 0, 2, ..., 50 of each reach
    with Image.open(out / GIF_FILE) as im:
        assert im.format == "GIF" and im.size == (640, 360)
        assert im.n_frames == expected
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
    assert durations[0] == 40 and durations[25] == REACH_END_PAUSE_MS
    assert (out / GIF_FILE).stat().st_size < 1_000_000


def test_defaults_replay_the_final_evaluation(run: Path) -> None:
    before = sorted(p.relative_to(run).as_posix() for p in run.rglob("*"))
    res = replay(run, n_reaches=3, gif=False)  # the run's radius, strength and evaluation seed
    tree = run.parents[5]  # .../outputs/runs: the replay mirrors the run's path beside it, outside the run
    assert tree.name == "runs"
    assert res.mcap_path == tree.parent / "replays" / run.relative_to(tree) / MCAP_FILE and res.gif_path is None
    assert sorted(p.relative_to(run).as_posix() for p in run.rglob("*")) == before
    final = read_reach_log(run / layout.EVAL_LOG_FILE).reaches
    mine = read_reach_log(res.mcap_path).reaches
    cols = ["success", "start_q1", "start_q2", "target_q1", "target_q2", "radius"]
    assert mine[cols].equals(final[cols].iloc[:3])


def test_a_run_by_its_fields_or_user_spelled_path(run: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """``--algo ddpg --her true --strength 1 --seed 0`` and ``her=true/strength=1`` name the run of ``run``."""
    monkeypatch.chdir(tmp_path)  # no params.yaml: --profile given (and --backend: the fixture's runs are sb3)
    outputs = run.parents[6]
    main(["--algo", "ddpg", "--her", "true", "--strength", "1", "--seed", "0", "--profile", "smoke", "--backend", "sb3",
          "--outputs", str(outputs), "--reaches", "1", "--no-gif", "--out", str(tmp_path / "a")])
    typed = Path(run.as_posix().replace("her=True", "her=true").replace("strength=1.0", "strength=1"))
    assert not typed.exists()
    main([str(typed), "--reaches", "1", "--no-gif", "--out", str(tmp_path / "b")])
    out = capsys.readouterr().out
    assert out.count(f"Replay of {layout.RunKey('ddpg', True, 1.0, 0).relpath}") == 2
    assert (tmp_path / "a" / MCAP_FILE).is_file() and (tmp_path / "b" / MCAP_FILE).is_file()


def test_onnx_controller_replays_like_torch(run: Path, tmp_path: Path) -> None:
    pytest.importorskip("onnxruntime")
    from armrepro.controllers.export import export_actor

    onnx_path = export_actor(run, tmp_path / "actor.onnx").onnx_path
    a = replay(run, 2, out_dir=tmp_path / "torch", seed=5, gif=False)
    b = replay(run, 2, out_dir=tmp_path / "onnx", seed=5, gif=False, onnx_path=onnx_path)
    assert b.settings["controller"].startswith("onnx:")
    assert a.reaches["success"].tolist() == b.reaches["success"].tolist()
    sa, sb = read_reach_log(a.mcap_path).steps, read_reach_log(b.mcap_path).steps
    cols = ["q1", "q2", "dq1", "dq2"] + [c for c in sa.columns if c.startswith("exc_")]
    np.testing.assert_allclose(sa[cols].to_numpy(), sb[cols].to_numpy(), atol=1e-4)


@pytest.mark.parametrize("argv, message", [
    (["--reaches", "0"], "--reaches must be at least 1"),
    (["--reaches", "-3"], "--reaches must be at least 1"),
    (["--radius", "0"], "--radius must be a positive length"),
    (["--radius", "-0.05"], "--radius must be a positive length"),
    (["--replay-strength", "0"], "--replay-strength must be > 0"),
    (["--replay-seed", "-1"], "--replay-seed must be >= 0"),
    (["--strength", "0.5"], "the replay's own muscle strength and seed are --replay-strength and --replay-seed"),
])
def test_bad_arguments(run: Path, argv: list[str], message: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([str(run), *argv])
    assert exc.value.code == 1
    assert message in capsys.readouterr().err


def test_missing_run_and_model(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path / "nope")])
    assert exc.value.code == 1 and "no such run directory" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path)])
    assert exc.value.code == 1 and "model.zip not found" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(60)  # measured 2.5 s
def test_cli_bad_argument_subprocess(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "armrepro.controllers.replay", str(tmp_path), "--reaches", "0"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "--reaches must be at least 1" in proc.stderr
