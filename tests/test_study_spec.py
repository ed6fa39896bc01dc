"""The study plan (issue 35, item 1): one typed record built by the one expansion of a sweep, written as plan.json
by the sweep before it trains, and read back, checked, by the stages."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from armrepro.cli.overrides import path_override
from armrepro.study.expand import build_plan, study_overrides
from armrepro.study.spec import SCHEMA, PlanError, StudyPlan
from armrepro.study.store import PlanMissing, load_plan, plan_path, read_plan, write_plan


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> StudyPlan:
    """The smoke profile's batched grid under a temporary out_root (16 runs, 8 conditions)."""
    root = tmp_path_factory.mktemp("plan") / "runs" / "smoke"
    return build_plan("smoke", ["backend=batched", path_override("out_root", root), "keep_stale=true"])


def test_the_plan_holds_every_run_with_its_identity_job_and_cost(plan: StudyPlan) -> None:
    from armrepro.runs.identity import config_hash, run_dir_of
    from armrepro.runs.schedule import training_cost

    assert (plan.profile, plan.backend, plan.overrides, plan.variant) == ("smoke", "batched", (), None)
    assert len(plan.runs) == 16 and len({r.run_dir for r in plan.runs}) == 16
    keys = [(r.key.algo, r.key.her, r.key.strength, r.key.seed) for r in plan.runs]
    assert keys == sorted(keys)
    for r in plan.runs:
        assert r.config_hash == config_hash(r.config) and r.run_dir == run_dir_of(r.config)
        assert r.cost == training_cost(r.config) > 0 and r.variant is None
    # batched: a condition's seeds are trained by its seed-0 job; Hydra numbers the jobs TD3 first
    for a in plan.runs:
        for b in plan.runs:
            same_condition = a.run_dir.parent == b.run_dir.parent
            assert (a.job == b.job) == same_condition, (a.key, b.key)
    assert plan.find("td3", True, 1.0, 0).job < plan.find("ddpg", True, 1.0, 0).job  # type: ignore[union-attr]
    assert plan.find("td3", True, 1.0, 7) is None


def test_sb3_jobs_train_one_run_each_and_a_batched_sweep_without_seed_0_trains_none() -> None:
    sb3 = build_plan("smoke", ["backend=sb3", "algo=td3", "her=true"])
    assert sorted(r.job for r in sb3.runs) == [0, 1, 2, 3] and sb3.overrides == ("algo=td3", 'her="true"')
    alone = build_plan("smoke", ["backend=batched", "algo=td3", "her=true", "strength=1.0", "seed=1"])
    assert [r.job for r in alone.runs] == [None]  # the seed=1 job of a batched sweep trains nothing


def test_json_round_trip_is_the_same_plan_and_the_same_bytes(plan: StudyPlan) -> None:
    text = plan.to_json()
    doc = json.loads(text)
    assert doc["schema"] == SCHEMA and len(doc["conditions"]) == 8 and len(doc["runs"]) == 16
    back = StudyPlan.from_json(text)
    assert back == plan and back.to_json() == text
    # a plan describes the runs beside it: read under another out_root, only the directories move
    moved = StudyPlan.from_json(text, "/elsewhere/runs/smoke")
    assert [r.run_dir.relative_to("/elsewhere/runs/smoke") for r in moved.runs] == \
        [r.run_dir.relative_to(plan.out_root) for r in plan.runs]
    assert [r.config_hash for r in moved.runs] == [r.config_hash for r in plan.runs]


@pytest.mark.parametrize("damage, words", [
    (lambda d: d.update(schema=2), "schema 2, this code reads schema 1"),
    (lambda d: d.pop("runs"), 'lacks "runs"'),
    (lambda d: d.update(kind="x"), "not a study plan"),
    (lambda d: d["runs"][3].update(config_hash="0" * 16), "the plan says 0000000000000000"),
    (lambda d: d["runs"][0].update(seed="0"), '"seed" is str, not int'),
    (lambda d: d["runs"][0].update(condition=99), "condition 99 is not one of the plan's 8"),
    (lambda d: d["runs"][0].update(run_dir="../../etc"), "is not algo="),
    (lambda d: d["conditions"][0]["env"].update(target_radius=-1.0), "condition 0 is not a config training accepts"),
    (lambda d: d["conditions"][0].update(nokey=1), "condition 0 is not a config training accepts"),
], ids=["schema", "no runs", "kind", "hash", "seed type", "condition", "run_dir", "bad value", "extra key"])
def test_a_damaged_plan_is_one_line_naming_what_is_wrong(plan: StudyPlan, damage, words: str) -> None:  # noqa: ANN001
    doc = json.loads(plan.to_json())
    damage(doc)
    with pytest.raises(PlanError) as err:
        StudyPlan.from_json(json.dumps(doc))
    assert words in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_the_store_writes_atomically_and_reads_only_the_plan_asked_for(plan: StudyPlan, tmp_path: Path) -> None:
    path = write_plan(plan)
    assert path == Path(plan.out_root) / "batched" / "plan.json" and not list(path.parent.glob("*.tmp"))
    assert load_plan(plan.out_root, "smoke", "batched") == plan
    with pytest.raises(PlanError, match="the plan of profile smoke, backend batched, overrides \\[\\], not of "
                                        "profile quick"):
        load_plan(plan.out_root, "quick", "batched")
    with pytest.raises(PlanMissing, match="no study plan there"):
        load_plan(plan.out_root, "smoke", "sb3")
    other = plan_path(plan.out_root, "batched", ("seed=0",))
    assert other.parent.name == "plans" and other != plan_path(plan.out_root, "batched", ("seed=1",))
    with pytest.raises(PlanMissing):
        load_plan(plan.out_root, "smoke", "batched", ("seed=0",))
    # out of date: written from other conf/ or by other expansion code
    stale = dataclasses.replace(plan, inputs="0" * 16)
    write_plan(stale)
    with pytest.raises(PlanError, match="out of date"):
        load_plan(plan.out_root, "smoke", "batched")
    write_plan(plan)
    # a copied runs tree keeps its plan: its runs are the copies
    copy = tmp_path / "copy" / "runs" / "smoke"
    shutil.copytree(Path(plan.out_root), copy)
    moved = load_plan(copy, "smoke", "batched")
    assert all(r.run_dir.is_relative_to(copy) for r in moved.runs)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(PlanError, match="not UTF-8"):
        read_plan(path)


def test_study_overrides_leave_out_the_place_and_what_changes_no_result() -> None:
    got = study_overrides(["profile=smoke", "backend=sb3", "out_root=/x", "keep_stale=true", "progress_bar=false",
                           "hydra.launcher.n_jobs=2", "hydra/launcher=basic", "her=true", "seed=range(0,2)"])
    assert got == ('her="true"', "seed=range(0,2)")


@pytest.mark.timeout(300)
def test_a_sweep_writes_its_plan_before_training_and_write_plan_trains_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], hydra_state: None) -> None:
    """``--write-plan -m``: the plan a sweep writes, nothing trained; a stage then reads it (its runs are missing)."""
    from armrepro.__main__ import cli
    from armrepro.stages.common import select_runs

    monkeypatch.chdir(tmp_path)
    root = tmp_path / "outputs" / "runs" / "smoke"
    with pytest.raises(SystemExit) as exit_:
        cli(["--write-plan", "-m", "profile=smoke", "backend=sb3", f"out_root={root}", "algo=td3"])
    assert exit_.value.code == 0
    path = Path(capsys.readouterr().out.strip())
    assert path == plan_path(root, "sb3", ("algo=td3",)) and path.is_file()
    assert sorted(p.relative_to(root).as_posix() for p in root.rglob("*")) == \
        ["sb3", "sb3/plans", path.relative_to(root).as_posix()]  # the plan alone: nothing trained
    with pytest.raises(SystemExit, match="8 of 8 runs of profile 'smoke' .* are missing"):
        select_runs("smoke", tmp_path / "outputs", False, "evaluate", "sb3", ["algo=td3"])
    with pytest.raises(SystemExit) as exit_:
        cli(["--write-plan", "profile=smoke", f"out_root={root}"])  # a single run has no plan
    assert exit_.value.code == 1 and capsys.readouterr().err == "error: a plan is a sweep's: add -m\n"
