"""The smoke profile through the real ``dvc repro`` in a temporary copy of the repository."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml
from helpers import PNG_MAGIC, copy_project, figure_links



def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env["DVC_NO_ANALYTICS"] = "1"
    env["MPLBACKEND"] = "Agg"
    return env


def dvc(repo: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    res = subprocess.run([str(Path(sys.executable).parent / "dvc"), *args], cwd=repo, env=_env(),
                         capture_output=True, text=True, timeout=3000)
    if check and res.returncode != 0:
        raise AssertionError(f"dvc {' '.join(args)} failed:\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}")
    return res


def ran_stages(out: str) -> set[str]:
    return set(re.findall(r"Running stage '([^']+)'", out))


@pytest.fixture(scope="module")
def repo(tmp_path_factory) -> Path:
    """A copy of the tracked (and new, not ignored) files, smoke profile, its own git repo."""
    dst = copy_project(tmp_path_factory.mktemp("pipeline") / "repo", {
        "profile": "smoke", "backend": "sb3", "evaluate": {"n-reaches": 6}, "shrink_target": {"n-reaches": 4},
        "robustness": {"n-sequences": 2, "n-reaches": 6},
        "reference": {"backend": "batched", "n-seeds": 2},  # the comparison, end to end
        "extra_training": {"max-per-class": 1},  # the extra-training experiment, end to end
        # a smoke sensitivity study, and a combination on the whole grid (shared-hparams changes DDPG only)
        "sensitivity": {"n-seeds": 1, "readings": ["action-noise"], "combination": ["shared-hparams"]}})
    first = dvc(dst, "repro")
    (dst / "first_repro.log").write_text(first.stdout)
    return dst


@pytest.mark.slow
@pytest.mark.timeout(3000)  # 5 tests: 402 s before the sensitivity, extra-training and combination stages; 16 min with them, beside a 2-core training
def test_every_stage_runs_and_the_report_is_complete(repo):
    out = (repo / "first_repro.log").read_text()
    assert ran_stages(out) == {"train", "evaluate", "shrink-target", "coactivation", "behaviour", "robustness",
                               "train-reference", "backend-compare", "extra-training", "sensitivity", "report"}
    study = repo / "outputs" / "smoke" / "sb3"
    report = (study / "report.md").read_text()
    headings = [line for line in report.splitlines() if line.startswith("## ")]
    for section in ("The arm model (Fig 1)", "Table I", "Fig 3", "Fig 4", "Fig 5", "Fig 6", "Fig 7", "Supplementary Fig 1",
                    "Supplementary Fig 2", "Supplementary Fig 3", "What the final controllers do", "claims",
                    'How robust is "trained"?',
                    "Training cost", "Why our numbers differ",
                    "Training backends compared"):
        assert any(section.lower() in h.lower() for h in headings), section
    links = figure_links(report)
    assert links
    for link in links:
        png = (study / link).resolve()
        assert png.is_file(), link
        assert png.read_bytes()[:8] == PNG_MAGIC, link
    runs = pd.read_csv(study / "eval" / "runs.csv")
    assert len(runs) == 16  # 2 algos x 2 HER x 2 strengths x 2 seeds
    # the study plans the stages read: train's, one per readings study (baseline, reading, combination), the reference's
    from armrepro.study.store import read_plan

    plan = read_plan(repo / "outputs" / "runs" / "smoke" / "sb3" / "plan.json")
    assert [(r.key.algo, r.key.her, r.key.strength, r.key.seed) for r in plan.runs] == \
        [(r.algo, r.her, r.strength, r.seed) for r in runs.itertuples()] and plan.out_root == "outputs/runs/smoke"
    assert len(list((repo / "outputs" / "sensitivity" / "runs" / "smoke" / "sb3" / "plans").glob("*.json"))) == 3
    # the comparison's (seeds 0, 1) and its batched sweep's own (seed 0, whose job trains both)
    assert len(list((repo / "outputs" / "runs" / "smoke-reference" / "batched" / "plans").glob("*.json"))) == 2
    behaviour = pd.read_csv(study / "behaviour" / "runs.csv")
    assert len(behaviour) == 16 and behaviour["label"].notna().all()
    robust = pd.read_csv(study / "robustness" / "sequences.csv")
    assert len(robust) == 16 * 2 and (robust["n_reaches"] == 6).all()
    assert "The robustness stage was not run" not in report
    ref = pd.read_csv(study / "backend_compare" / "runs.csv")
    assert sorted(ref["condition"]) == ["DDPG-HER", "DDPG-HER", "TD3-HER", "TD3-HER"]
    assert set(ref["backend"]) == {"batched"} and set(runs["backend"]) == {"sb3"}
    backends = report[report.index("## Training backends compared"):]
    assert "backend **sb3**" in backends and "backend **batched**" in backends
    assert "(n=2)" in backends and "Not available" not in backends
    # the smoke sensitivity study: baseline and one reading, 4 conditions x 1 seed at 100 %, in the report
    sens = repo / "outputs" / "sensitivity" / "smoke" / "sb3"
    for sub in ("", "reading=action-noise/"):
        sruns = pd.read_csv(sens / f"{sub}eval" / "runs.csv")
        assert len(sruns) == 4 and set(sruns["strength"]) == {1.0}, sub
    why = report[report.index("## Why our numbers differ"):]
    # the report shows what each reading moves and the findings per study (the detail is why.md's)
    assert "| `baseline`" in why and "| action-noise" in why and "Not available" not in why.split("## ")[1]
    index = yaml.safe_load((sens / "index.json").read_text())
    combo = [st for st in index["studies"] if st["combination"]]
    assert [(st["name"], st["n_runs"]) for st in combo] == [("combination shared-hparams", 16)]
    assert len(pd.read_csv(repo / combo[0]["study"] / "eval" / "runs.csv")) == 16  # relative to the repo
    assert "`combination shared-hparams` (16 runs) agrees with the paper on" in why
    # runs the main study trained first (same config and code) are copied, not retrained: the baseline's 4
    # (seed 0 at 100 %) and the combination's 8 TD3 runs (shared-hparams changes DDPG only), 2 of them shared
    order = re.findall(r"Running stage '([^']+)'", out)
    assert index["adopted_runs"] == (10 if order.index("train") < order.index("sensitivity") else 0)
    extra = pd.read_csv(study / "extra_training" / "runs.csv")
    assert len(extra) >= 1 and set(extra["class"]) <= {"failed", "borderline"}
    assert (extra["steps"] == 2 * extra["steps_before"]).all()  # +1 x the smoke budget
    # Table I counts equal a recount from the evaluation table
    rows = {}
    for line in report.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and re.fullmatch(r"\d+/\d+ = [\d.]+", cells[2]):
            rows[(cells[0], cells[1])] = cells[2].split(" ")[0]
    for (cond, strength), part in runs.groupby(["condition", "strength"]):
        k, n = int(part["trained"].sum()), len(part)
        assert rows[(f"{strength * 100:g} %", cond)] == f"{k}/{n}"


@pytest.mark.slow
@pytest.mark.timeout(180)  # measured 3.4 s alone, 15 s beside other work: a guard against hangs
def test_second_repro_does_nothing(repo):
    res = dvc(repo, "repro")
    assert ran_stages(res.stdout) == set()


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_replay_and_export_by_name_leave_the_pipeline_up_to_date(repo):
    """A replay by fields and an export by a user-spelled path write outside the tracked run tree."""
    import importlib.util

    dvc(repo, "commit", "-f")
    assert "up to date" in dvc(repo, "status").stdout
    run = subprocess.run([sys.executable, "-m", "armrepro.controllers.replay", "--algo", "td3", "--her", "true", "--strength",
                          "1", "--seed", "0", "--reaches", "2", "--every", "10"],  # profile, backend: params.yaml
                         cwd=repo, env=_env(), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    rel = Path("smoke", "sb3", "algo=td3", "her=True", "strength=1.0", "seed=0")
    assert (repo / "outputs" / "replays" / rel / "replay.mcap").is_file()
    assert (repo / "outputs" / "replays" / rel / "replay.gif").is_file()
    if importlib.util.find_spec("onnx") is not None:
        typed = "outputs/runs/smoke/sb3/algo=ddpg/her=false/strength=0.5/seed=1"  # the user's spelling
        exp = subprocess.run([sys.executable, "-m", "armrepro.controllers.export", typed], cwd=repo, env=_env(),
                             capture_output=True, text=True, timeout=300)
        assert exp.returncode == 0, exp.stderr
        assert (repo / "outputs" / "exports" / "smoke" / "sb3" / "algo=ddpg" / "her=False" / "strength=0.5"
                / "seed=1" / "actor.onnx").is_file()
    status = dvc(repo, "status").stdout
    assert "up to date" in status and "changed" not in status, status


@pytest.mark.slow
@pytest.mark.timeout(400)  # measured 31-83 s
def test_report_parameter_reruns_only_report(repo):
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["report"]["dpi"] = 90
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    res = dvc(repo, "repro")
    assert ran_stages(res.stdout) == {"report"}


@pytest.mark.slow
@pytest.mark.timeout(180)  # measured 9.4 s
def test_missing_run_makes_evaluate_fail_naming_it(repo):
    victim = repo / "outputs" / "runs" / "smoke" / "sb3" / "algo=td3" / "her=False" / "strength=0.5" / "seed=1"
    (victim / "done.json").unlink()
    res = dvc(repo, "repro", "--single-item", "evaluate", check=False)
    assert res.returncode != 0
    assert "algo=td3/her=False/strength=0.5/seed=1" in res.stdout + res.stderr
