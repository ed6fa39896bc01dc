"""SAC +- HER through backend=sb3: an algorithm plugged in by its registry row, its YAML and its SB3 class (issue 36).

The three files the algorithm needed (docs/extending.md): ``src/armrepro/algorithms.py`` (the row),
``conf/algo/sac.yaml`` (its settings, each with its source) and ``src/armrepro/rl/algos.py`` (``SB2SAC``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch as th
from helpers import crash_after_checkpoint, curve_without_timing, policy_files, smoke, write_study_plan
from hydra.core.global_hydra import GlobalHydra

from armrepro.config import ConfigError, compose_config, validate
from armrepro.runs import layout
from armrepro.runs.identity import config_hash, run_dir_of

ROOT = Path(__file__).resolve().parents[1]
SAC_KWARGS = {"ent_coef": "auto", "target_update_interval": 1, "target_entropy": "auto"}


@pytest.fixture(autouse=True)
def _no_global_hydra():
    yield
    GlobalHydra.instance().clear()


def test_sac_is_a_registry_row_with_its_yaml_and_class() -> None:
    from stable_baselines3 import SAC

    from armrepro.algorithms import ALGORITHMS, condition_label
    from armrepro.rl.algos import ALGOS, RandomExplorationMixin, SplitLRMixin
    from armrepro.rl.build import model_kwargs

    assert ALGORITHMS["sac"].batched is False and condition_label("sac", True) == "SAC-HER"
    cls = ALGOS["sac"]
    assert issubclass(cls, SAC) and issubclass(cls, RandomExplorationMixin) and issubclass(cls, SplitLRMixin)
    cfg = compose_config(["algo=sac", "backend=sb3"])
    a = cfg.algo
    assert a.kwargs == SAC_KWARGS and (a.policy_delay, a.target_policy_noise, a.actor_lr) == (None, None, None)
    assert (a.gamma, a.learning_rate, a.batch_size, a.learning_starts, list(a.net_arch)) == (0.95, 1e-3, 256, 1000,
                                                                                             [64, 64])
    kw = model_kwargs(cfg)
    assert {k: kw[k] for k in SAC_KWARGS} == SAC_KWARGS and "policy_delay" not in kw
    assert kw["random_exploration"] == 0.0 and kw["action_noise"] is None and kw["policy"] == "MultiInputPolicy"


def test_the_batched_backend_refuses_sac_at_composition_naming_it() -> None:
    from armrepro.cli.overrides import override_problem

    with pytest.raises(ConfigError) as err:
        compose_config(["algo=sac", "backend=batched"])
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("config key 'algo.name' is not implemented by backend=batched")
    assert "'sac'" in msg and "use backend=sb3" in msg
    assert override_problem(["algo=sac", "backend=batched"]) == msg


def test_sac_kwargs_are_the_rows_and_typos_get_the_closest(tmp_path: Path) -> None:
    from armrepro.cli.overrides import override_problem

    cfg = compose_config(["algo=sac", "backend=sb3"])
    assert compose_config(["algo=sac", "backend=sb3", "algo.kwargs.ent_coef=0.1"]).algo.kwargs["ent_coef"] == 0.1
    assert override_problem(["algo=sac", "backend=sb3", "algo.kwargs.ent_coeff=0.1"]) == (
        "unknown config key 'algo.kwargs.ent_coeff'; did you mean 'algo.kwargs.ent_coef'?")
    with pytest.raises(ConfigError, match="'algo.kwargs.foo' is not a keyword argument of sac"):
        validate(replace(cfg, algo=replace(cfg.algo, kwargs={**SAC_KWARGS, "foo": 1})))
    with pytest.raises(ConfigError, match="'algo.kwargs.target_entropy' must be set for sac"):
        validate(replace(cfg, algo=replace(cfg.algo, kwargs={"ent_coef": "auto", "target_update_interval": 1})))
    with pytest.raises(ConfigError, match="'algo.kwargs.ent_coef' is not a keyword argument of td3 .td3 takes none"):
        td3 = compose_config(["algo=td3", "backend=sb3"])
        validate(replace(td3, algo=replace(td3.algo, kwargs={"ent_coef": "auto"})))
    with pytest.raises(ConfigError, match="'algo.policy_delay' must be set for td3"):
        td3 = compose_config(["algo=td3", "backend=sb3"])
        validate(replace(td3, algo=replace(td3.algo, policy_delay=None)))


def test_sac_config_hash_covers_its_kwargs() -> None:
    base = compose_config(["algo=sac", "backend=sb3", "profile=smoke"])
    other = compose_config(["algo=sac", "backend=sb3", "profile=smoke", "algo.kwargs.ent_coef=0.1"])
    assert config_hash(base) != config_hash(other)
    assert run_dir_of(other).parents[3].name == "algo.kwargs.ent_coef=0.1"  # its own variant directory
    assert run_dir_of(base).parents[3].name == "sb3"  # the defaults: no variant


@pytest.mark.timeout(900)
def test_sac_her_learns_and_resumes_bit_identically(tmp_path: Path) -> None:
    """Gradient steps from step 101 (learning_starts 100), a crash after the checkpoint at step 200, resumed."""
    from armrepro.runs import driver

    ovs = ["algo=sac", "her=true", "algo.learning_starts=100"]
    whole = smoke(f"out_root={tmp_path / 'whole'}", *ovs)
    done = driver.train_run(whole)
    assert done["steps"] == 400 and done["condition"] == "SAC-HER"
    cut = smoke(f"out_root={tmp_path / 'cut'}", *ovs)
    crash_after_checkpoint(cut, 200)
    driver.train_run(cut)
    assert "resumed from step 200" in (run_dir_of(cut) / layout.TRAIN_LOG_FILE).read_text()
    pd.testing.assert_frame_equal(curve_without_timing(run_dir_of(cut)), curve_without_timing(run_dir_of(whole)))
    assert policy_files(run_dir_of(cut)) == policy_files(run_dir_of(whole))


def test_sac_with_the_sb2_critic_layout_and_tf_init_builds() -> None:
    from armrepro.config import env_kwargs
    from armrepro.rl.build import build_model
    from armrepro.rl.policies import SB2DDPGCritic
    from armrepro.task import ArmReachEnv

    cfg = compose_config(["algo=sac", "backend=sb3", "profile=smoke", "algo.fidelity.critic_action_after_first_layer=true",
                          "algo.fidelity.tf_init=true", "algo.fidelity.obs_clip=5.0", "algo.learning_starts=50"])
    model = build_model(cfg, ArmReachEnv(**env_kwargs(cfg)), seed=0)
    assert isinstance(model.critic, SB2DDPGCritic) and isinstance(model.critic_target, SB2DDPGCritic)
    assert all(float(lin.bias.detach().abs().max()) == 0.0 for lin in model.actor.modules()
               if isinstance(lin, th.nn.Linear))  # tf_init: zero biases
    model.learn(100)  # trains (gradient steps from step 51) without error
    assert model._n_updates > 0


@pytest.fixture(scope="module")
def sac_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``python -m armrepro algo=sac her=true|false backend=sb3 profile=smoke out_root=<tmp>``: the outputs root."""
    outputs = tmp_path_factory.mktemp("sac") / "outputs"
    for her in ("true", "false"):
        res = subprocess.run([sys.executable, "-m", "armrepro", "algo=sac", f"her={her}", "backend=sb3", "profile=smoke",
                              f"out_root={outputs / 'runs' / 'smoke'}"], capture_output=True, text=True, timeout=1200,
                             cwd=ROOT)
        assert res.returncode == 0, res.stderr[-3000:]
        assert "done: sac her=" in res.stderr
    return outputs


GRID = ["--backend", "sb3", "--override", "algo=sac", "--override", "strength=1.0", "--override", "seed=0"]


@pytest.mark.timeout(1800)
def test_sac_trains_logs_and_is_evaluated_by_the_stages(sac_runs: Path) -> None:
    from armrepro.logs import read_reach_log
    from armrepro.publish import tables
    from armrepro.stages import evaluate, shrink_target

    runs = sorted((sac_runs / "runs" / "smoke" / "sb3").glob("algo=sac/her=*/strength=1.0/seed=0"))
    assert [r.parent.parent.name for r in runs] == ["her=False", "her=True"]
    for run in runs:
        done = json.loads((run / layout.DONE_FILE).read_text())
        assert done["steps"] == 400 and done["condition"] in ("SAC", "SAC-HER") and done["backend"] == "sb3"
        curve = pd.read_csv(run / layout.CURVE_FILE)
        assert list(curve["step"]) == [0, 200, 400] and list(curve.columns) == tables.CURVE_COLUMNS
        assert read_reach_log(run / layout.EVAL_LOG_FILE) is not None
    params = ROOT / "params.yaml"
    args = ["--params", str(params), "--profile", "smoke", "--outputs", str(sac_runs), *GRID]
    write_study_plan(sac_runs, "smoke", "sb3", *GRID[3::2])  # its sweep's plan (GRID's overrides)
    evaluate.main(args)
    shrink_target.main(args)
    study = sac_runs / "smoke" / "sb3"
    ev = pd.read_csv(study / "eval" / "runs.csv")
    assert sorted(ev["condition"]) == ["SAC", "SAC-HER"] and (ev["n_reaches"] == 100).all()
    reaches = pd.read_csv(study / "eval" / "reaches.csv")
    assert len(reaches) == 200 and set(reaches["algo"]) == {"sac"}
    shrink = pd.read_csv(study / "shrink_target" / "runs.csv")
    assert sorted(set(shrink["condition"])) == ["SAC", "SAC-HER"]
    # the report picks the conditions up from the study's tables: SAC rows in its tables, SAC in its curves
    from armrepro.stages import coactivation
    from armrepro.stages import report as report_stage

    coactivation.main(args)
    assert report_stage.main(args) in (0, None)
    text = (study / "report.md").read_text()
    cells = [{c.strip() for c in line.strip("|").split("|")} for line in text.splitlines() if line.startswith("|")]
    assert sum("SAC" in row for row in cells) >= 5 and sum("SAC-HER" in row for row in cells) >= 5
    assert not any(row & {"TD3", "TD3-HER", "DDPG", "DDPG-HER"} for row in cells)  # no condition the study lacks
    assert (study / "figures").is_dir() and any((study / "figures").glob("*.png"))


@pytest.mark.timeout(900)
def test_sac_exports_its_deterministic_actor_to_onnx(sac_runs: Path, tmp_path: Path) -> None:
    """The ONNX actor is SAC's deterministic action (tanh of the mean), as predict(deterministic=True) gives it."""
    from armrepro.controllers.export import OnnxActor, export_actor, random_observations
    from armrepro.runs import load_controller

    run = next((sac_runs / "runs" / "smoke" / "sb3").glob("algo=sac/her=True/strength=1.0/seed=0"))
    res = export_actor(run, tmp_path / "actor.onnx")
    assert res.max_abs_diff is not None and res.max_abs_diff <= 1e-5
    assert "tanh" in res.sidecar["preprocessing"]["steps"]
    model = load_controller(run)
    actor = OnnxActor(res.onnx_path)
    obs = random_observations(model.observation_space, 64, np.random.default_rng(1))
    want = model.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(actor(obs), want, atol=1e-5)
    again = model.predict(obs, deterministic=True)[0]
    assert np.array_equal(want, again)  # deterministic: no sample drawn
