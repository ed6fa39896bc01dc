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
    # no .progress-* left; multirun.log holds Hydra's per-job listing (kept off the console); the sweep's plan
    assert sorted(d.name for d in (tmp_path / "runs").iterdir()) == ["batched", "multirun.log", "multirun.yaml"]
    assert [d.name for d in (tmp_path / "runs" / "batched").iterdir()] == ["plans"]
    assert [p.suffix for p in (tmp_path / "runs" / "batched" / "plans").iterdir()] == [".json"]


def test_slurm_launcher_dry_run_renders_the_array_job(tmp_path: Path, monkeypatch) -> None:
    """`-m hydra/launcher=slurm` without a cluster: the plugin's own launch() builds the submitit executor from
    conf/hydra/launcher/slurm.yaml and hands it the jobs; the submission is stopped there (nothing is sent to
    sbatch) and the sbatch script it would send is rendered and checked. `srun` is a stub that is never run."""
    import pytest

    submitit = pytest.importorskip("submitit")
    from omegaconf import OmegaConf

    plugin = pytest.importorskip("hydra_plugins.hydra_submitit_launcher.submitit_launcher")
    stub = tmp_path / "bin" / "srun"
    stub.parent.mkdir()
    stub.write_text("#!/bin/sh\nexit 99\n")  # submitit's SlurmExecutor only checks that srun exists
    stub.chmod(0o755)
    monkeypatch.setenv("PATH", f"{stub.parent}:{__import__('os').environ['PATH']}")
    monkeypatch.chdir(tmp_path)
    with initialize_config_module("armrepro.conf", version_base="1.3"):
        cfg = compose("config", overrides=["hydra/launcher=slurm", "hydra.launcher.partition=cpu", "profile=smoke",
                                           f"out_root={tmp_path}/runs"], return_hydra_config=True)
    params = {k: v for k, v in OmegaConf.to_container(cfg.hydra.launcher, resolve=True).items() if k != "_target_"}
    launcher = plugin.SlurmLauncher(**params)
    launcher.config = cfg
    seen: dict = {}

    def no_submission(executor, fn, *job_args):  # AutoExecutor.map_array: where sbatch would be called
        seen["executor"], seen["jobs"] = executor._executor, list(zip(*job_args))
        return []

    monkeypatch.setattr(submitit.AutoExecutor, "map_array", no_submission)
    jobs = [["algo=td3", "her=true", "seed=0"], ["algo=ddpg", "her=true", "seed=0"], ["algo=td3", "her=false", "seed=0"]]
    assert launcher.launch(jobs, initial_job_idx=0) == []
    ex = seen["executor"]
    assert type(ex).__name__ == "SlurmExecutor" and [j[0] for j in seen["jobs"]] == jobs
    ex.parameters["map_count"] = len(jobs)
    script = ex._make_submission_file_text("python -u -m submitit.core._submit FOLDER", "dry-run")
    for line in ("#SBATCH --array=0-2%3", "#SBATCH --cpus-per-task=1", "#SBATCH --mem=2GB", "#SBATCH --time=60",
                 "#SBATCH --partition=cpu", "#SBATCH --job-name=train",
                 f"#SBATCH --output={tmp_path}/outputs/.submitit/%A_%a/%A_%a_0_log.out"):
        assert line in script.splitlines(), (line, script)
    assert "/runs/" not in script  # the job logs stay out of the DVC-tracked runs tree
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bin", "runs"]  # the sweep dir only; nothing submitted
