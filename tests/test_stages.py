"""Pipeline stages in isolation: grid expansion, missing-run checks, lockstep evaluation, coactivation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from armrepro.arm import MUSCLE_NAMES
from armrepro.runs import layout
from armrepro.runs.evaluation import run_reaches, run_reaches_batch
from armrepro.stages import coactivation
from armrepro.stages.common import select_runs
from armrepro.stages.grid import expand_grid, split_finished
from armrepro.task import ArmReachEnv, EnvConf


def test_grid_sizes_follow_the_profiles():
    paper = expand_grid("paper")
    assert len(paper) == 256
    assert {(r.key.algo, r.key.her, r.key.strength) for r in paper} == {
        (a, h, s) for a in ("ddpg", "td3") for h in (False, True) for s in (0.5, 1.0)}
    assert sorted({r.key.seed for r in paper}) == list(range(32))
    assert all(r.config.profile.total_timesteps == 100_000 for r in paper)
    smoke = expand_grid("smoke")
    assert len(smoke) == 16 and len({r.config_hash for r in smoke}) == 16
    assert len(expand_grid("smoke", ["algo=td3", "seed=0"])) == 4


def test_missing_runs_are_named(tmp_path, capsys):
    runs = expand_grid("smoke", ["algo=td3", "her=false", "strength=1.0"])
    done, missing = split_finished(runs, tmp_path / "runs")
    assert done == [] and len(missing) == 2 and all(why == "not started" for _, why in missing)
    # a done.json from another config does not count
    d = layout.run_dir(tmp_path / "runs", runs[0].key)
    d.mkdir(parents=True)
    (d / layout.DONE_FILE).write_text('{"config_hash": "other"}')
    _, missing = split_finished(runs, tmp_path / "runs")
    assert "another config" in missing[0][1]
    with pytest.raises(SystemExit, match="algo=ddpg/her=False/strength=0.5/seed=0"):
        select_runs("smoke", tmp_path, allow_partial=False, stage="evaluate")


def test_lockstep_batch_equals_single_env_evaluations():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(8, 6))

    def policy(obs):  # a deterministic, state-dependent stand-in controller, batched or not
        x = np.concatenate([obs["achieved_goal"], obs["desired_goal"], obs["observation"]], axis=-1)
        return 1 / (1 + np.exp(-(x @ w)))

    radii = (0.2, 0.075, 0.025)
    batch = run_reaches_batch(policy, [ArmReachEnv(EnvConf(target_radius=r)) for r in radii], 6, seed=3)
    for i, r in enumerate(radii):
        single = run_reaches(policy, ArmReachEnv(EnvConf(target_radius=r)), 6, seed=3)
        part = batch[batch["env"] == i].reset_index(drop=True)
        np.testing.assert_array_equal(part["success"], single["success"])
        np.testing.assert_allclose(part["return"], single["return"], rtol=1e-12)
        np.testing.assert_allclose(part["start_q1"], single["start_q1"])
    assert batch.groupby("env")["success"].mean().is_monotonic_decreasing


def _cmds(rows):
    df = pd.DataFrame(rows, columns=list(MUSCLE_NAMES))
    for c, v in {"algo": "td3", "her": True, "strength": 1.0, "condition": "TD3-HER", "seed": 0}.items():
        df[c] = v
    return df


def test_coactivation_counts_on_crafted_commands():
    cmds = _cmds([[0.0, 0.0, 1.0, 1.0, 1.0, 0.0],    # 3 active, all extreme
                  [0.5, 0.02, 0.98, 0.2, 0.0, 0.0],  # 3 active (0.5, 0.98, 0.2), 4 extreme
                  [0.11, 0.11, 0.11, 0.11, 0.0, 0.1]])  # 4 active (0.1 is not > 0.1)
    na = coactivation.n_active(cmds, 0.1)
    assert dict(zip(na["n_active"], na["count"])) == {0: 0, 1: 0, 2: 0, 3: 2, 4: 1, 5: 0, 6: 0}
    assert na["fraction"].sum() == pytest.approx(1.0)
    ex = coactivation.extremes(cmds, 0.05, 0.95).set_index("muscle")
    assert ex.loc["all", "n_commands"] == 18
    assert ex.loc["all", "frac_below"] == pytest.approx(7 / 18)  # zeros and 0.02
    assert ex.loc["all", "frac_above"] == pytest.approx(4 / 18)
    assert ex.loc["brachialis", "frac_extreme"] == pytest.approx(2 / 3)
    hist = coactivation.histograms(cmds)
    assert hist.groupby("muscle")["count"].sum().eq(3).all()
    top = hist[(hist["muscle"] == "brachialis") & (hist["bin_hi"] == 1.0)]
    assert int(top["count"].iloc[0]) == 2  # 1.0 and 0.98 land in the last bin


def test_runs_of_either_backend_count(tmp_path):
    import dataclasses
    import json

    from armrepro.config import Backend
    from armrepro.runs.train import config_hash

    run = expand_grid("smoke", ["algo=td3", "her=true", "strength=1.0", "seed=0"])[0]
    d = layout.run_dir(tmp_path, run.key)
    d.mkdir(parents=True)
    batched = config_hash(dataclasses.replace(run.config, backend=Backend.batched))
    assert batched != run.config_hash
    (d / layout.DONE_FILE).write_text(json.dumps({"config_hash": batched}))
    done, missing = split_finished([run], tmp_path)
    assert done == [run] and missing == []


# --- stage options: defaults only in params.yaml ---------------------------------------------
def test_stage_defaults_come_from_params_yaml(tmp_path, monkeypatch) -> None:
    import yaml

    from armrepro.stages.common import parser
    from armrepro.stages.defaults import StageParser

    params = yaml.safe_load((Path(__file__).resolve().parents[1] / "params.yaml").read_text())
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({**params, "evaluate": {"n-reaches": 7, "radius": 0.01}}))
    ap = parser("python -m armrepro.stages.evaluate", "d", ("pipeline", "workers", "evaluate"),
                ["--params", str(path)])
    ap.add_param("--n-reaches", type=int, help="reaches")
    ap.add_param("--radius", type=float, help="radius")
    a = ap.parse_args(["--params", str(path), "--jobs", "3"])
    assert (a.profile, a.jobs, a.allow_partial, a.n_reaches, a.radius) == (params["profile"], 3, False, 7, 0.01)
    assert "(default: 7)" in ap.format_help() and ap.prog == "python -m armrepro.stages.evaluate"
    monkeypatch.chdir(tmp_path)  # no params.yaml here: the options are required
    bare = StageParser("python -m armrepro.stages.coactivation", "d", ("coactivation",), [])
    bare.add_param("--low", type=float, help="low")
    with pytest.raises(SystemExit):
        bare.parse_args([])
    assert bare.parse_args(["--low", "0.1"]).low == 0.1


def test_dvc_flags_are_the_stage_options() -> None:
    """Every key dvc.yaml passes to a stage (its params.yaml sections) is an option of that stage."""
    import yaml

    root = Path(__file__).resolve().parents[1]
    params = yaml.safe_load((root / "params.yaml").read_text())
    stages = yaml.safe_load((root / "dvc.yaml").read_text())["stages"]
    for name, st in stages.items():
        cmd = st["cmd"]
        if "armrepro.stages." not in cmd:
            continue
        module = cmd.split()[2]
        out = subprocess.run([sys.executable, "-m", module, "--help"], cwd=root, capture_output=True,
                             text=True, check=True).stdout
        assert f"python -m {module}" in out
        for sec in (w[2:-1] for w in cmd.split() if w.startswith("${") and w[2:-1] in params):
            keys = params[sec] if isinstance(params[sec], dict) else {sec: params[sec]}
            for key in keys:
                assert f"--{key}" in out, (name, key)
