"""The submitit launchers: where their logs go (said once at launch), one schema warning, no stray directories."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from hydra import compose, initialize_config_module

from armrepro.runs.progress import submitit_log_hint


def _launcher(name: str):
    with initialize_config_module("armrepro.conf", version_base="1.3"):
        return compose("config", overrides=[f"hydra/launcher={name}"], return_hydra_config=True).hydra.launcher


def test_submitit_local_folder_has_no_job_id_placeholder() -> None:
    # submitit's local executor makes the unsubstituted folder too: a %j in it leaves a literal `%j` directory
    folder = str(_launcher("submitit_local").submitit_folder)
    assert "%" not in folder and folder.startswith("outputs/.submitit") and "runs" not in folder
    assert str(_launcher("slurm").submitit_folder).startswith("outputs/.submitit/")  # outside the DVC out


def test_log_hint_names_the_log_files(tmp_path: Path) -> None:
    hint = submitit_log_hint(f"{tmp_path}/%j")
    assert hint == f"submitit: each job's output is in {tmp_path}/<job id>/<job id>_<task>_log.out and _log.err"


def test_submitit_local_sweep_warns_once_says_where_the_logs_are_and_leaves_no_stray_dirs(tmp_path: Path) -> None:
    """One no-op job (batched seed 1, ~15 s): the schema warning once, the log location, only the log folder."""
    cmd = [sys.executable, "-m", "armrepro", "-m", "hydra/launcher=submitit_local", "profile=smoke", "backend=batched",
           "algo=ddpg", "her=false", "strength=1.0", "seed=1", f"out_root={tmp_path}/runs"]
    p = subprocess.run(cmd, check=False, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stderr.count("is validated against ConfigStore schema") == 1
    logs = tmp_path / "outputs/.submitit/local"
    assert f"[armrepro] submitit: each job's output is in {logs}/<job id>_<task>_log.out" in p.stderr
    assert [d.name for d in (tmp_path / "outputs/.submitit").iterdir()] == ["local"]
    assert list(logs.glob("*_0_log.err")), "the job's stderr log"
    # no .progress-* left; multirun.log holds Hydra's per-job listing (kept off the console)
    assert sorted(d.name for d in (tmp_path / "runs").iterdir()) == ["multirun.log", "multirun.yaml"]
