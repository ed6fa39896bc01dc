"""A code change never leaves stale results: edit the arm model in a copy of the project, rerun ``dvc repro``.

The copy runs its *own* source (``PYTHONPATH=<copy>/src``), so the edit is what trains. Without the
override the sweep retrains every run and the report changes; with ``pipeline.keep-stale: true`` the
same kind of edit keeps the runs and the report labels them stale.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml
from helpers import copy_project

PARAMS_PY = Path("src/armrepro/arm/params.py")
T_ACT_LINE = re.compile(r"t_act: float = (?P<v>[0-9.]+)")


def _env(repo: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["PYTHONPATH"] = str(repo / "src")  # the copy's source, not the installed checkout's
    env.update(DVC_NO_ANALYTICS="1", MPLBACKEND="Agg")
    return env


def _dvc(repo: Path, *args: str) -> str:
    res = subprocess.run([str(Path(sys.executable).parent / "dvc"), *args], cwd=repo, env=_env(repo),
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, f"dvc {' '.join(args)} failed:\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}"
    return res.stdout + res.stderr


def _set_t_act(repo: Path, value: float) -> None:
    path = repo / PARAMS_PY
    text, n = T_ACT_LINE.subn(f"t_act: float = {value}", path.read_text(), count=1)
    assert n == 1, "the activation time constant line of arm/params.py was not found"
    path.write_text(text)


def _dones(repo: Path) -> dict[str, dict]:
    root = repo / "outputs" / "runs" / "smoke" / "sb3"
    return {p.parent.relative_to(root).as_posix(): json.loads(p.read_text()) for p in sorted(root.rglob("done.json"))}


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the project (tracked and new files) on the smoke profile, trained once."""
    dst = copy_project(tmp_path_factory.mktemp("stale") / "repo", {
        "profile": "smoke", "backend": "sb3", "evaluate": {"n-reaches": 4}, "shrink_target": {"n-reaches": 2},
        "reference": {"n-seeds": 0}})
    (dst / "src" / "armrepro" / "conf").symlink_to(Path("..", "..", "conf"))  # armrepro.conf from the copy
    _dvc(dst, "repro")
    return dst


@pytest.mark.slow
@pytest.mark.timeout(2400)
def test_an_arm_edit_retrains_the_runs_and_changes_the_report_and_keep_stale_labels_them(repo):
    study = repo / "outputs" / "smoke" / "sb3"
    before = _dones(repo)
    assert len(before) == 16
    report0 = (study / "report.md").read_text()
    runs0 = pd.read_csv(study / "eval" / "runs.csv")
    assert "STALE" not in report0

    # 1. a number of the arm model changes: every run is retrained, the tables and report change
    _set_t_act(repo, 0.02)
    out = _dvc(repo, "repro")
    assert "run(s) are stale: the code changed since they were trained" in out
    after = _dones(repo)
    assert sorted(after) == sorted(before)
    for rel, done in after.items():
        assert done["code_fingerprint"] != before[rel]["code_fingerprint"], rel
    runs1 = pd.read_csv(study / "eval" / "runs.csv")
    assert not runs1["mean_return"].equals(runs0["mean_return"])
    report1 = (study / "report.md").read_text()
    assert report1 != report0 and "STALE" not in report1

    # 2. the same kind of edit with pipeline.keep-stale: the runs are kept, and labelled in the report
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["pipeline"]["keep-stale"] = True
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    _set_t_act(repo, 0.03)
    out = _dvc(repo, "repro")
    assert "kept because keep_stale=true" in out
    assert _dones(repo) == after  # not retrained: done.json byte for byte the same content
    report2 = (study / "report.md").read_text()
    assert "16 STALE RUN(S)" in report2
    meta = json.loads((study / "eval" / "meta.json").read_text())
    assert len(meta["stale_runs"]) == 16
