"""One training run end to end: artifacts, skip, determinism, crash-and-resume, sweeps."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import curve_without_timing, replay_final_eval, smoke

from armrepro.config import compose_config
from armrepro.logs import read_reach_log
from armrepro.runs import layout
from armrepro.runs.driver import train_run
from armrepro.runs.identity import config_hash, run_dir_of, runs_root_of
from armrepro.runs.schedule import eval_points

SMOKE = ["profile=smoke", "backend=sb3"]


def smoke_cfg(tmp_path: Path, *overrides: str):
    return smoke(f"out_root={tmp_path}", *overrides)


def tree_state(root: Path) -> dict[str, tuple[int, bytes]]:
    return {str(p.relative_to(root)): (p.stat().st_mtime_ns, p.read_bytes())
            for p in sorted(root.rglob("*")) if p.is_file()}


def policy_weights(run: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(run / layout.MODEL_FILE) as z:
        return {n: z.read(n) for n in z.namelist() if n.endswith(".pth")}


def test_eval_points():
    assert eval_points(100_000, 15_000) == [0, 15_000, 30_000, 45_000, 60_000, 75_000, 90_000, 100_000]
    assert eval_points(400, 200) == [0, 200, 400]


@pytest.mark.parametrize("algo, her", [("td3", "true"), ("ddpg", "false")])
def test_smoke_run_artifacts_and_skip(tmp_path, algo, her):
    cfg = smoke_cfg(tmp_path, f"algo={algo}", f"her={her}")
    run = run_dir_of(cfg)
    result = train_run(cfg)
    assert run.relative_to(tmp_path).as_posix() == f"sb3/algo={algo}/her={her.capitalize()}/strength=1.0/seed=0"
    for name in (layout.CONFIG_FILE, layout.VERSIONS_FILE, layout.CURVE_FILE, layout.MODEL_FILE,
                 layout.EVAL_LOG_FILE, layout.DONE_FILE, layout.TRAIN_LOG_FILE):
        assert (run / name).is_file(), name
    assert not (run / layout.CHECKPOINT_DIR).exists()
    done = json.loads((run / layout.DONE_FILE).read_text())
    assert done["config_hash"] == config_hash(cfg) == result["config_hash"]
    # done.json is written last
    assert (run / layout.DONE_FILE).stat().st_mtime_ns >= max(
        p.stat().st_mtime_ns for p in run.iterdir() if p.name != layout.DONE_FILE)
    curve = pd.read_csv(run / layout.CURVE_FILE)
    assert curve["step"].tolist() == [0, 200, 400]
    assert curve["sim_minutes"].iloc[-1] == pytest.approx(400 * 0.02 / 60)
    assert set(curve.columns) >= {"fraction_success", "ttt_median", "ttt_q25", "ttt_q75", "mean_return",
                                  "wall_s", "cpu_s"}
    assert curve["wall_s"].is_monotonic_increasing
    # the final evaluation's reaches are in the MCAP log and agree with the learning curve
    rlog = read_reach_log(run / layout.EVAL_LOG_FILE)
    assert len(rlog.reaches) == cfg.profile.n_eval_reaches
    assert rlog.reaches["success"].mean() == curve["fraction_success"].iloc[-1]
    assert len(rlog.steps) == cfg.profile.n_eval_reaches * 51  # t = 0 sample + 50 steps
    assert rlog.metadata["run"]["config_hash"] == done["config_hash"]
    # the saved controller reproduces the final evaluation exactly
    rerun, logged = replay_final_eval(run, cfg)
    np.testing.assert_array_equal(rerun["success"].to_numpy(), logged["success"].to_numpy())
    np.testing.assert_allclose(rerun["target_q1"], logged["target_q1"])
    # a finished run is skipped and writes nothing
    before = tree_state(tmp_path)
    again = train_run(cfg)
    assert again == done
    assert tree_state(tmp_path) == before


def test_leftover_checkpoints_of_a_finished_run_are_removed_by_the_next_sweep(tmp_path):
    cfg = smoke_cfg(tmp_path, "algo=ddpg", "her=false")
    train_run(cfg)
    run = run_dir_of(cfg)
    done = (run / layout.DONE_FILE).read_bytes()
    leftover = run / layout.CHECKPOINT_DIR / "step_000000200"  # as if killed after done.json was written
    leftover.mkdir(parents=True)
    (leftover / "replay_buffer.pkl").write_bytes(b"x" * 100)
    train_run(cfg)
    assert not (run / layout.CHECKPOINT_DIR).exists()
    assert (run / layout.DONE_FILE).read_bytes() == done  # still finished, not retrained


def test_other_setting_lands_in_its_own_directory_and_leaves_the_first_run_untouched(tmp_path):
    cfg = smoke_cfg(tmp_path, "algo=ddpg", "her=false")
    first = train_run(cfg)
    before = tree_state(tmp_path)
    cfg2 = smoke_cfg(tmp_path, "algo=ddpg", "her=false", "env.target_radius=0.05")
    assert config_hash(cfg2) != config_hash(cfg)
    second = train_run(cfg2)
    run2 = run_dir_of(cfg2)
    assert run2 != run_dir_of(cfg)
    assert run2.relative_to(tmp_path).as_posix() == "sb3/env.target_radius=0.05/algo=ddpg/her=False/strength=1.0/seed=0"
    assert json.loads((run2.parents[3] / layout.VARIANT_FILE).read_text())["settings"] == {"env.target_radius": 0.05}
    assert second["config_hash"] == config_hash(cfg2) != first["config_hash"]
    after = tree_state(tmp_path)
    assert {k: v for k, v in after.items() if k in before} == before  # the first run: not a byte changed
    assert train_run(cfg) == json.loads((run_dir_of(cfg) / layout.DONE_FILE).read_text())  # skipped: finished
    assert first["config_hash"] == config_hash(cfg)


def test_same_seed_same_results(tmp_path):
    runs = []
    for sub in ("a", "b"):
        cfg = smoke_cfg(tmp_path / sub, "algo=ddpg", "her=true")
        train_run(cfg)
        runs.append(run_dir_of(cfg))
    pd.testing.assert_frame_equal(curve_without_timing(runs[0]), curve_without_timing(runs[1]))
    assert policy_weights(runs[0]) == policy_weights(runs[1])
    other = smoke_cfg(tmp_path / "c", "algo=ddpg", "her=true", "seed=1")
    run_c = run_dir_of(other)
    train_run(other)
    assert policy_weights(run_c) != policy_weights(runs[0])


def _cli(out_root: Path, *overrides: str, multirun: bool = False) -> list[str]:
    """The training command on the smoke profile; a ``backend=`` among ``overrides`` replaces SMOKE's (a key is
    given once: the command line refuses a key given twice)."""
    keys = {o.split("=", 1)[0] for o in overrides}
    base = [o for o in SMOKE if o.split("=", 1)[0] not in keys]
    return [sys.executable, "-m", "armrepro", *(["-m"] if multirun else []), *base, f"out_root={out_root}",
            *overrides]


@pytest.mark.slow
@pytest.mark.timeout(600)  # measured 74-122 s
def test_sigkill_mid_training_resumes_to_the_same_result(tmp_path):
    overrides = ("algo=td3", "her=true", "profile.total_timesteps=1200", "profile.eval_every=200")
    # reference: uninterrupted
    ref_root = tmp_path / "ref"
    subprocess.run(_cli(ref_root, *overrides), check=True, capture_output=True, timeout=600)
    # killed as soon as its second checkpoint exists, then rerun with the same command
    root = tmp_path / "killed"
    proc = subprocess.Popen(_cli(root, *overrides), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cfg = compose_config([*SMOKE, f"out_root={root}", *overrides])
    run = run_dir_of(cfg)
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if list((run / layout.CHECKPOINT_DIR).glob("step_000000400")):
            break
        time.sleep(0.02)
    assert proc.poll() is None, "run finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (run / layout.DONE_FILE).exists()
    partial = pd.read_csv(run / layout.CURVE_FILE)
    assert 0 < partial["step"].max() < 1200
    res = subprocess.run(_cli(root, *overrides), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "resumed" in (run / layout.TRAIN_LOG_FILE).read_text()
    ref_run = run_dir_of(compose_config([*SMOKE, f"out_root={ref_root}", *overrides]))
    pd.testing.assert_frame_equal(curve_without_timing(run), curve_without_timing(ref_run))
    assert policy_weights(run) == policy_weights(ref_run)


@pytest.mark.slow
@pytest.mark.timeout(400)  # measured 27-41 s
def test_submitit_local_sweep_two_jobs_and_rerun_skips(tmp_path):
    cmd = _cli(tmp_path, "hydra/launcher=submitit_local", "algo=ddpg", "her=false", "strength=1.0", "seed=0,1",
               "profile.total_timesteps=200", "profile.eval_every=100",
               f"hydra.launcher.submitit_folder={tmp_path}/.submitit/%j", multirun=True)
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    root = runs_root_of(smoke_cfg(tmp_path, "profile.total_timesteps=200", "profile.eval_every=100"))
    keys = layout.find_runs(root)
    assert [(k.algo, k.her, k.seed) for k in keys] == [("ddpg", False, 0), ("ddpg", False, 1)]
    assert all(layout.is_finished(root, k) for k in keys)
    before = tree_state(root / "algo=ddpg")
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0
    assert tree_state(root / "algo=ddpg") == before


@pytest.mark.slow
@pytest.mark.timeout(300)  # measured 15-29 s
def test_joblib_sweep_one_failing_job_does_not_stop_the_other(tmp_path):
    # DDPG with TD3's policy delay fails validation inside its own job (a bad value of a swept key is rejected
    # before any job starts: tests/test_command_line_refusals.py); the TD3 job must still finish
    cmd = _cli(tmp_path, "algo=td3,ddpg", "her=false", "strength=1.0", "seed=0", "algo.policy_delay=2",
               "profile.total_timesteps=200", "profile.eval_every=100", multirun=True)
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode != 0
    assert "config key 'algo.policy_delay'" in res.stderr
    root = runs_root_of(smoke_cfg(tmp_path, "algo=td3", "profile.total_timesteps=200", "profile.eval_every=100"))
    keys = layout.find_runs(root)
    assert [(k.seed, layout.is_finished(root, k)) for k in keys] == [(0, True)]


@pytest.mark.slow
@pytest.mark.timeout(300)  # measured 18-29 s
def test_batched_backend_from_the_cli_groups_seeds(tmp_path):
    """backend=batched: the seed=0 job trains the condition's seeds, other seed jobs do nothing."""
    common = ("backend=batched", "algo=td3", "her=true", "strength=1.0", "profile.n_seeds=2")
    res = subprocess.run(_cli(tmp_path, *common, "seed=0,1", multirun=True), capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "trained by the seed=0 job" in res.stderr
    root = runs_root_of(smoke_cfg(tmp_path, *common))
    assert root.relative_to(tmp_path).as_posix() == "batched"  # smoke has 2 seeds: no variant
    keys = layout.find_runs(root)
    assert [k.seed for k in keys] == [0, 1] and all(layout.is_finished(root, k) for k in keys)
    for k in keys:
        done = json.loads(layout.artifact(root, k, layout.DONE_FILE).read_text())
        assert done["backend"] == "batched"
        cfg = smoke_cfg(tmp_path, *common, f"seed={k.seed}")
        assert done["config_hash"] == config_hash(cfg) != config_hash(smoke_cfg(tmp_path, f"seed={k.seed}"))
        # the saved SB3 model of each seed reproduces the final evaluation its batched training logged
        rerun, logged = replay_final_eval(root / k.relpath, cfg)
        np.testing.assert_array_equal(rerun["success"].to_numpy(), logged["success"].to_numpy())
        np.testing.assert_allclose(rerun["target_q1"], logged["target_q1"])
        assert rerun["return"].mean() == pytest.approx(
            pd.read_csv(layout.artifact(root, k, layout.CURVE_FILE))["mean_return"].iloc[-1], abs=1e-9)
    assert policy_weights(root / keys[0].relpath) != policy_weights(root / keys[1].relpath)
