"""Batched stage evaluation equals the per-run path reach for reach: rollouts, stage tables and MCAP logs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch as th
import yaml
from helpers import REPO, smoke, train_smoke_run, write_study_plan

from armrepro.batched.evaluation import run_reaches_batched
from armrepro.config import env_kwargs
from armrepro.logs import ReachLogWriter, read_reach_log
from armrepro.publish import tables
from armrepro.rl.build import build_model
from armrepro.runs.evaluation import run_reaches, run_reaches_batch
from armrepro.runs.schedule import eval_seed
from armrepro.stages import evaluate, shrink_target
from armrepro.stages.batch_eval import ExactActors, group_key, group_runs
from armrepro.stages.batch_shrink import run_reaches_radii
from armrepro.study.expand import expand_grid
from armrepro.task import ArmReachEnv

#: output biases that make the untrained actors hold a posture, so that some reaches succeed
HOLD = th.tensor([-0.6, -0.8, -0.2, -0.6, 0.0, -0.6])


def holding_models(cfg: Any, seeds: list[int]) -> list[Any]:
    """SB3 models of ``cfg`` (seeds' own init) whose actors hold postures, each a little differently."""
    models = [build_model(cfg, ArmReachEnv(**env_kwargs(cfg)), seed=s) for s in seeds]
    with th.no_grad():
        for j, m in enumerate(models):
            [*_, last] = [x for x in m.actor.mu.modules() if isinstance(x, th.nn.Linear)]
            last.bias[:] = HOLD + 0.05 * j
    return models


def predict_of(model: Any) -> Any:
    return lambda o: model.predict(o, deterministic=True)[0]


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_exact_actors_equal_sb3_predict_on_any_rows(algo: str) -> None:
    cfg = smoke(f"algo={algo}")
    models = holding_models(cfg, [0, 1, 2])
    actors = ExactActors(models, cfg)
    rng = np.random.default_rng(0)
    for n in (1, 3, 5):
        obs = {"achieved_goal": rng.uniform(0, 2, (n, 2)).astype(np.float32),
               "desired_goal": rng.uniform(0, 2, (n, 2)).astype(np.float32),
               "observation": rng.uniform(-9, 9, (n, 4)).astype(np.float32)}  # beyond DDPG's obs clip
        flat = np.concatenate([obs["achieved_goal"], obs["desired_goal"], obs["observation"]], axis=1)
        for k, m in enumerate(models):
            np.testing.assert_array_equal(actors.seed_actions(k, flat), m.predict(obs, deterministic=True)[0])


def test_an_algorithm_without_a_batched_actor_is_evaluated_by_its_own_predict(monkeypatch: pytest.MonkeyPatch) -> None:
    """Not a batched row (SAC): each seed's own SB3 predict on the same rows; the rollouts equal the per-run path."""
    import armrepro.batched.update as update

    cfg = smoke("algo=td3")
    models = holding_models(cfg, [0, 1])
    stacked = ExactActors(models, cfg)
    monkeypatch.setattr(update, "SUPPORTED", ("ddpg",))  # td3 as an algorithm the batched backend lacks
    alone = ExactActors(models, cfg)
    assert alone.actor is None and alone.models == models
    rng = np.random.default_rng(1)
    flat = np.concatenate([rng.uniform(0, 2, (3, 4)), rng.uniform(-9, 9, (3, 4))], axis=1).astype(np.float32)
    for k in range(2):
        np.testing.assert_array_equal(alone.seed_actions(k, flat), stacked.seed_actions(k, flat))
    seeds = [eval_seed(s) for s in (0, 1)]
    kw = env_kwargs(cfg, target_radius=0.2)
    for k, table in enumerate(run_reaches_batched(alone, kw, 3, seeds, None)):
        pd.testing.assert_frame_equal(table, run_reaches(predict_of(models[k]), ArmReachEnv(**kw), 3, seeds[k]),
                                      check_exact=True)
    kws = [env_kwargs(cfg, target_radius=r) for r in (0.2, 0.025)]
    for k, table in enumerate(run_reaches_radii(alone, kws, 2, seeds)):
        ref = run_reaches_batch(predict_of(models[k]), [ArmReachEnv(**kw) for kw in kws], 2, seeds[k])
        pd.testing.assert_frame_equal(table, ref, check_exact=True)


def test_exact_actors_refuse_another_architecture() -> None:
    models = holding_models(smoke("algo=td3"), [0])
    with pytest.raises(ValueError, match="shape"):
        ExactActors(models, smoke("algo=td3", "algo.net_arch=[32,32]"))


@pytest.mark.parametrize("terminate", [False, True])
def test_batched_evaluate_rollout_and_logs_equal_per_run(tmp_path: Path, terminate: bool) -> None:
    cfg = smoke("algo=td3", f"env.terminate_on_success={str(terminate).lower()}")
    models = holding_models(cfg, [0, 1, 2])
    seeds = [eval_seed(s) for s in (0, 1, 2)]
    kw = env_kwargs(cfg, target_radius=0.2)  # large targets: some reaches succeed
    writers = [ReachLogWriter(tmp_path / f"b{k}.mcap") for k in range(3)]
    batched = run_reaches_batched(ExactActors(models, cfg), kw, 5, seeds, writers)
    for w in writers:
        w.close()
    for k, m in enumerate(models):
        with ReachLogWriter(tmp_path / f"r{k}.mcap") as w:
            ref = run_reaches(predict_of(m), ArmReachEnv(**kw), 5, seeds[k], log=w)
        pd.testing.assert_frame_equal(batched[k], ref, check_exact=True)
        assert (tmp_path / f"b{k}.mcap").read_bytes() == (tmp_path / f"r{k}.mcap").read_bytes()
    assert 0 < sum(int(t["success"].sum()) for t in batched) < 15  # successes and failures both occur
    if terminate:
        assert len({int(n) for t in batched for n in t["n_steps"]}) > 1  # reaches of different lengths


@pytest.mark.parametrize("terminate", [False, True])
def test_batched_shrink_rollout_equals_per_run(terminate: bool) -> None:
    cfg = smoke("algo=ddpg", f"env.terminate_on_success={str(terminate).lower()}")
    models = holding_models(cfg, [0, 1, 2])
    seeds = [eval_seed(s) for s in (3, 4, 5)]
    radii = (0.2, 0.075, 0.025)
    kws = [env_kwargs(cfg, target_radius=r) for r in radii]
    batched = run_reaches_radii(ExactActors(models, cfg), kws, 4, seeds)
    for k, m in enumerate(models):
        ref = run_reaches_batch(predict_of(m), [ArmReachEnv(**kw) for kw in kws], 4, seeds[k])
        pd.testing.assert_frame_equal(batched[k], ref, check_exact=True)
    both = pd.concat(batched)
    assert both["success"].any() and not both["success"].all()
    if terminate:  # some radii end early: the masked lockstep is exercised
        assert both["n_steps"].nunique() > 1


def test_runs_group_by_what_evaluation_depends_on_not_by_seed() -> None:
    grid = expand_grid("smoke")
    groups = group_runs(grid, lambda r: group_key(r, 0.075))
    # HER changes neither the actor nor the evaluation env: with and without it share a group
    assert len(groups) == 4 and all(len(g) == 4 for g in groups)
    for g in groups:
        assert len({(grid[i].key.algo, grid[i].key.strength) for i in g}) == 1
    # another radius or another env setting is another group
    assert group_key(grid[0], 0.075) != group_key(grid[0], 0.05)


# --- the stages, batched against --per-run, on trained smoke runs ----------------------------------
GRID = ["--override", "her=true", "--override", "strength=1.0"]


@pytest.fixture(scope="module")
def smoke_study(smoke_her_runs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(outputs root with 4 smoke runs: DDPG and TD3 with HER, seeds 0 and 1; params file)."""
    base = tmp_path_factory.mktemp("batch_eval")
    outputs = base / "outputs"
    for rd in smoke_her_runs.values():
        shutil.copytree(rd, outputs / "runs" / "smoke" / rd.relative_to(rd.parents[4]))
    for algo in ("ddpg", "td3"):
        train_smoke_run(outputs / "runs" / "smoke", f"algo={algo}", "her=true", "seed=1")
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params.update(profile="smoke", backend="sb3")
    params["workers"]["jobs"] = 1
    params["evaluate"]["n-reaches"] = 4
    params["shrink_target"].update({"n-reaches": 3, "radii": [0.075, 0.025]})
    (base / "params.yaml").write_text(yaml.safe_dump(params))
    write_study_plan(outputs, "smoke", "sb3", *GRID[1::2])  # its sweep's plan (GRID's overrides)
    return outputs, base / "params.yaml"


def _stage_outputs(outputs: Path, stage_dir: Path) -> Path:
    return outputs / "smoke" / "sb3" / Path(stage_dir).relative_to(tables.OUTPUTS)


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_evaluate_and_shrink_target_batched_equal_per_run(smoke_study: tuple[Path, Path], tmp_path: Path,
                                                          jobs: str) -> None:
    src, params = smoke_study
    outputs = tmp_path / "outputs"  # one root for both: the logs' metadata names the run directory
    shutil.copytree(src / "runs", outputs / "runs")
    got: dict[str, dict[str, Any]] = {}
    for mode in ("batched", "per-run"):
        args = ["--params", str(params), "--outputs", str(outputs), *GRID, "--jobs", jobs]
        extra = ["--per-run"] if mode == "per-run" else []
        evaluate.main(args + extra)
        shrink_target.main(args + extra)
        ev, sh = _stage_outputs(outputs, tables.EVAL_DIR), _stage_outputs(outputs, tables.SHRINK_DIR)
        logs = sorted(ev.rglob("*.mcap"))
        got[mode] = {
            "tables": {p.relative_to(outputs).as_posix(): pd.read_csv(p)
                       for p in (*sorted(ev.glob("*.csv")), *sorted(sh.glob("*.csv")))},
            "logs": {p.relative_to(ev).as_posix(): p.read_bytes() for p in logs},
            "meta": json.loads((ev / "meta.json").read_text())["evaluation"],
        }
    b, r = got["batched"], got["per-run"]
    assert (b["meta"], r["meta"]) == ("batched", "per-run")
    assert sorted(b["tables"]) == sorted(r["tables"]) and len(b["tables"]) == 5
    for name, df in r["tables"].items():
        pd.testing.assert_frame_equal(b["tables"][name], df, check_exact=True, obj=name)
    reaches = r["tables"]["smoke/sb3/eval/reaches.csv"]
    assert len(reaches) == 4 * 4 and reaches["seed"].nunique() == 2
    assert len(r["logs"]) == 4 and b["logs"].keys() == r["logs"].keys()
    for name, data in r["logs"].items():
        assert b["logs"][name] == data, name  # byte for byte, metadata included
    log = read_reach_log(_stage_outputs(outputs, tables.EVAL_DIR) / name)
    assert len(log.reaches) == 4 and log.metadata["run"]["stage"] == "evaluate"
