"""Extra training (armrepro.runs.extension): a finished run resumed from its end state continues exactly."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest
from helpers import smoke

from armrepro.runs import layout
from armrepro.runs.driver import train_runs
from armrepro.runs.extension import extend_runs, extension_points, is_finished
from armrepro.runs.identity import run_key

TIMING = ["wall_s", "cpu_s"]


def _condition(root: Path, backend: str, total: int, seeds: list[int]) -> tuple[list, list[Path]]:
    cfg = smoke("algo=td3", "her=true", f"out_root={root}", f"backend={backend}",
                f"profile.total_timesteps={total}", "profile.eval_every=200")
    cfgs = [replace(cfg, seed=s) for s in seeds]
    return cfgs, [layout.run_dir(root / backend, run_key(c)) for c in cfgs]


def test_extension_points() -> None:
    assert extension_points(400, 200, 400) == [600, 800]
    assert extension_points(400, 300, 400) == [700, 800]
    with pytest.raises(ValueError, match="extra_steps"):
        extension_points(400, 200, 0)


@pytest.mark.parametrize("backend,seeds", [("batched", [0, 1]), ("sb3", [0, 1])])
def test_extension_equals_one_longer_run(tmp_path: Path, backend: str, seeds: list[int]) -> None:
    """Train 400 steps then extend by 400 = train 800 steps in one go: the same curve rows, bit for bit."""
    short, short_dirs = _condition(tmp_path / "short", backend, 400, seeds)
    long, long_dirs = _condition(tmp_path / "long", backend, 800, seeds)
    train_runs(short, short_dirs)
    train_runs(long, long_dirs)
    for d in short_dirs:
        assert (d / layout.FINAL_STATE_DIR / "COMPLETE").is_file()
    out = [tmp_path / "extra" / f"seed={c.seed}" for c in short]
    results = extend_runs(short, short_dirs, out, 400)
    for d, o, res in zip(long_dirs, out, results):
        want = pd.read_csv(d / layout.CURVE_FILE).drop(columns=TIMING)
        got = pd.read_csv(o / layout.CURVE_FILE).drop(columns=TIMING)
        assert list(got["step"]) == [0, 200, 400, 600, 800]
        pd.testing.assert_frame_equal(got, want)
        assert res["steps"] == 800 and json.loads((o / layout.DONE_FILE).read_text())["steps"] == 800
        assert (o / layout.MODEL_FILE).is_file()
    assert all(is_finished(o, d, 400) for o, d in zip(out, short_dirs))
    assert not is_finished(out[0], short_dirs[0], 200)
    mtime = (out[0] / layout.DONE_FILE).stat().st_mtime_ns
    extend_runs(short, short_dirs, out, 400)  # finished: skipped, nothing rewritten
    assert (out[0] / layout.DONE_FILE).stat().st_mtime_ns == mtime


def test_extension_needs_the_end_state(tmp_path: Path) -> None:
    cfgs, dirs = _condition(tmp_path, "batched", 200, [0])
    train_runs(cfgs, dirs)
    shutil.rmtree(dirs[0] / layout.FINAL_STATE_DIR)
    with pytest.raises(FileNotFoundError, match="final_state"):
        extend_runs(cfgs, dirs, [tmp_path / "x"], 200)
    other = [replace(cfgs[0], algo=replace(cfgs[0].algo, gamma=0.9))]
    (dirs[0] / layout.DONE_FILE).unlink()  # retrain: the end state is back
    train_runs(cfgs, dirs)
    with pytest.raises(ValueError, match="another config or code"):
        extend_runs(other, dirs, [tmp_path / "y"], 200)
