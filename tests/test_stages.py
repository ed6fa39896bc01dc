"""Pipeline stages in isolation: grid expansion, missing-run checks, lockstep evaluation, coactivation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import write_study_plan

from armrepro.arm import MUSCLE_NAMES
from armrepro.runs import layout
from armrepro.runs.evaluation import run_reaches, run_reaches_batch
from armrepro.stages import coactivation
from armrepro.stages.common import select_runs, study_root
from armrepro.stages.grid import split_finished
from armrepro.study.expand import expand_grid, study_variant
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


def _grid(tmp_path, *overrides):
    return expand_grid("smoke", ["backend=sb3", *overrides, f"out_root={tmp_path / 'runs' / 'smoke'}"])


def test_missing_and_stale_runs_are_named(tmp_path):
    from armrepro.runs.identity import code_fingerprint

    runs = _grid(tmp_path, "algo=td3", "her=false", "strength=1.0")
    st = split_finished(runs)
    assert st.finished == [] and len(st.missing) == 2 and all(why == "not started" for _, why in st.missing)
    # a done.json from another config, or from other code, does not count: the run is stale
    d = runs[0].run_dir
    assert d == tmp_path / "runs/smoke/sb3/algo=td3/her=False/strength=1.0/seed=0"
    d.mkdir(parents=True)
    (d / layout.DONE_FILE).write_text('{"config_hash": "other"}')
    st = split_finished(runs)
    assert "another config" in st.stale[0][1] and len(st.missing) == 1
    (d / layout.DONE_FILE).write_text(json.dumps({"config_hash": runs[0].config_hash, "code_fingerprint": "old"}))
    st = split_finished(runs)
    assert [r for r, _ in st.stale] == [runs[0]] and "other code" in st.stale[0][1]
    (d / layout.DONE_FILE).write_text(json.dumps({"config_hash": runs[0].config_hash,
                                                  "code_fingerprint": code_fingerprint()["id"]}))
    assert split_finished(runs).finished == [runs[0]]
    with pytest.raises(SystemExit, match="no study plan there.*--write-plan -m profile=smoke backend=sb3 out_root="):
        select_runs("smoke", tmp_path, allow_partial=False, stage="evaluate")  # what the stage reads: the plan
    write_study_plan(tmp_path, "smoke", "sb3")
    with pytest.raises(SystemExit, match="algo=ddpg/her=False/strength=0.5/seed=0"):
        select_runs("smoke", tmp_path, allow_partial=False, stage="evaluate")


def test_stages_refuse_stale_runs_unless_told(tmp_path):
    runs = _grid(tmp_path)
    for r in runs:
        r.run_dir.mkdir(parents=True)
        (r.run_dir / layout.DONE_FILE).write_text(json.dumps({"config_hash": r.config_hash,
                                                              "code_fingerprint": "old"}))
    write_study_plan(tmp_path, "smoke", "sb3")
    with pytest.raises(SystemExit, match="16 of 16 runs .* are stale"):
        select_runs("smoke", tmp_path, allow_partial=False, stage="evaluate")
    sel = select_runs("smoke", tmp_path, allow_partial=False, stage="evaluate", keep_stale=True)
    assert len(sel.runs) == 16 and len(sel.stale) == 16 and sel.missing == []


def test_a_variant_study_has_its_own_runs_and_tables(tmp_path):
    base = _grid(tmp_path, "algo=td3", "her=true", "strength=1.0", "seed=0")[0]
    var = _grid(tmp_path, "algo=td3", "her=true", "strength=1.0", "seed=0", "env.target_radius=0.05")[0]
    bat = _grid(tmp_path, "algo=td3", "her=true", "strength=1.0", "seed=0", "backend=batched")[0]
    assert len({base.run_dir, var.run_dir, bat.run_dir}) == 3
    assert var.run_dir.parents[3].name == "env.target_radius=0.05"
    assert bat.run_dir.parents[3].name == "batched"
    assert study_variant([var]) == "env.target_radius=0.05" and study_variant([base]) is None
    assert study_root(tmp_path, "smoke", "sb3", "env.target_radius=0.05") == \
        tmp_path / "smoke/sb3/env.target_radius=0.05"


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
    shown = " ".join(ap.format_help().split())
    assert f"(default: 7, from {path} evaluate.n-reaches)" in shown and ap.prog == "python -m armrepro.stages.evaluate"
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
