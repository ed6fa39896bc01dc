"""One home for every value (issue 35): strength's default, the study's strengths, the runs root, the observation layout.

Each value is imported from its one definition and every other place is checked to agree with it or to
derive from it; the places that cannot import it (YAML, DVC, the env's docstring) are read as text.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import inspect
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from armrepro.arm.params import DEFAULT_STRENGTH, N_MUSCLES, ArmParams
from armrepro.paths import OUTPUTS_ROOT, RUNS_DIR, RUNS_ROOT
from armrepro.study.sweep import grid_axis, study_strengths
from armrepro.task.observation import ACT_DIM, OBS_DIM, OBS_KEYS, OBS_LAYOUT, OBS_SLICES, box_bounds

ROOT = Path(__file__).resolve().parents[1]


def _conf_text(*parts: str) -> str:
    return importlib.resources.files("armrepro.conf").joinpath(*parts).read_text()


# --- strength's default ---------------------------------------------------------------------
def test_strength_default_has_one_home() -> None:
    from armrepro.config import Config, compose_config
    from armrepro.task.env import ArmReachEnv

    assert DEFAULT_STRENGTH == 1.0  # the paper's 100 % condition
    assert ArmParams().strength == DEFAULT_STRENGTH
    assert {f.name: f.default for f in dataclasses.fields(Config)}["strength"] == DEFAULT_STRENGTH
    assert inspect.signature(ArmReachEnv.__init__).parameters["strength"].default == DEFAULT_STRENGTH
    # conf/config.yaml does not set it again: a bare run composes the schema's default
    assert "strength" not in (yaml.safe_load(_conf_text("config.yaml")) or {})
    assert compose_config([]).strength == DEFAULT_STRENGTH


# --- the study's strengths ------------------------------------------------------------------
def test_study_strengths_have_one_home_per_profile() -> None:
    assert study_strengths() == study_strengths("paper") == (0.5, 1.0)
    assert grid_axis("strength") == ("0.5", "1.0")
    assert study_strengths("quick") == (1.0,) and study_strengths("smoke") == (0.5, 1.0)
    # the grid file has no strength axis of its own; every profile has its strengths file, and the
    # composed sweep takes exactly that file's axis, after the grid's keys (so it varies fastest)
    from armrepro.config import CONFIG_MODULE, CONFIG_NAME, VERSION_BASE

    assert "strength" not in (yaml.safe_load(_conf_text("sweep", "grid.yaml")) or {})
    def options(*group: str) -> list[str]:
        folder = importlib.resources.files("armrepro.conf").joinpath(*group)
        return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))

    profiles = options("profile")
    assert profiles == options("sweep", "strengths") == ["paper", "quick", "smoke"]
    from hydra import compose, initialize_config_module

    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        for profile in profiles:
            params = compose(CONFIG_NAME, overrides=[f"profile={profile}"], return_hydra_config=True).hydra.sweeper.params
            assert list(params) == ["algo", "her", "seed", "strength"]
            assert tuple(float(v) for v in str(params.strength).split(",")) == study_strengths(profile)
    # the stages that check a strength against the study read the grid; the report keeps no list of its
    # own (it reads the strengths from the study's tables: tests/test_report_conditions.py)
    from armrepro.report import paper, results

    assert not hasattr(paper, "STRENGTHS") and not hasattr(results, "FIGURE_STRENGTHS")
    src = (ROOT / "src/armrepro/stages/train_reference.py").read_text()
    assert "study_strengths(a.profile)" in src and "(0.5, 1.0)" not in src


def test_train_reference_refuses_a_strength_outside_the_grid(tmp_path, capsys) -> None:
    from armrepro.stages import train_reference

    params = tmp_path / "params.yaml"
    params.write_text((ROOT / "params.yaml").read_text())
    with pytest.raises(SystemExit) as exc:
        train_reference.main(["--params", str(params), "--outputs", str(tmp_path / "o"), "--strength", "0.7"])
    assert exc.value.code not in (0, None)
    assert "quick study's muscle strengths 1 (conf/sweep/strengths/quick.yaml)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_reference.main(["--params", str(params), "--outputs", str(tmp_path / "o"), "--profile", "paper",
                              "--strength", "0.7"])
    assert "paper study's muscle strengths 0.5, 1" in capsys.readouterr().err


def test_grid_axis_refuses_what_the_profile_decides() -> None:
    with pytest.raises(ValueError, match="depends on the composed config"):
        grid_axis("seed")
    with pytest.raises(KeyError, match="no strength axis"):
        grid_axis("strength", "mine")


# --- the runs root --------------------------------------------------------------------------
def test_runs_root_has_one_home() -> None:
    from armrepro.config import Config, compose_config
    from armrepro.publish import tables
    from armrepro.runs import layout
    from armrepro.stages.common import runs_root

    assert RUNS_ROOT == f"{OUTPUTS_ROOT}/{RUNS_DIR}" == "outputs/runs"
    assert tables.OUTPUTS == Path(OUTPUTS_ROOT) and tables.RUNS_ROOT == Path(RUNS_ROOT)
    assert {f.name: f.default for f in dataclasses.fields(Config)}["out_root"] == RUNS_ROOT + "/${profile.name}"
    assert "out_root" not in (yaml.safe_load(_conf_text("config.yaml")) or {})
    assert compose_config(["profile=smoke"]).out_root == f"{RUNS_ROOT}/smoke"
    assert runs_root(OUTPUTS_ROOT, "smoke") == Path(RUNS_ROOT) / "smoke"
    run = Path(RUNS_ROOT) / "smoke/sb3/algo=td3/her=True/strength=1.0/seed=0"
    assert layout.runs_tree_of(run) == Path(RUNS_ROOT)
    # DVC reads no Python: every runs path of dvc.yaml (but the readings study's, under its own root) lies
    # in the runs tree
    dvc = (ROOT / "dvc.yaml").read_text()
    outs = [o for o in re.findall(r"^\s*- (\S*/runs/\S*?):?$", dvc, flags=re.M) if not o.startswith("${sensitivity")]
    assert len(outs) >= 8 and all(o.startswith(RUNS_ROOT + "/${profile}") for o in outs), outs


# --- the observation layout -----------------------------------------------------------------
def test_observation_layout_has_one_home() -> None:
    from armrepro.batched import nets
    from armrepro.controllers.export import ELEMENTS

    assert list(OBS_KEYS) == sorted(OBS_KEYS)  # SB3's CombinedExtractor concatenates the sorted keys
    assert OBS_DIM == sum(e.size for e in OBS_LAYOUT.values()) == 8 and ACT_DIM == N_MUSCLES == 6
    assert (nets.OBS_DIM, nets.ACT_DIM, nets.OBS_KEYS) == (OBS_DIM, ACT_DIM, OBS_KEYS)
    assert (nets.AG, nets.DG) == (OBS_SLICES["achieved_goal"], OBS_SLICES["desired_goal"])
    assert nets.NetSpec().obs_dim == OBS_DIM and nets.NetSpec().act_dim == ACT_DIM
    assert ELEMENTS == {k: tuple((e.name, e.unit, e.meaning) for e in v.elements) for k, v in OBS_LAYOUT.items()}


def test_env_docstring_table_is_the_layout() -> None:
    from armrepro.task.env import ArmReachEnv

    rows = re.findall(r"^\s*\| (\d+)\s+\| (\w+)\.(\w+)\s+\| ([^|]+?)\s+\| ([^|]+?)\s+\|", ArmReachEnv.__doc__, re.M)
    expected = [(str(OBS_SLICES[k].start + i), k, e.name, e.meaning, e.unit)
                for k in OBS_KEYS for i, e in enumerate(OBS_LAYOUT[k].elements)]
    assert rows == expected


def test_env_and_batched_env_observe_the_layout() -> None:
    from armrepro.batched.envs import BatchedArmEnv
    from armrepro.task.env import ArmReachEnv

    env = ArmReachEnv()
    p = env.params
    assert list(env.observation_space.spaces) == list(OBS_KEYS)
    for k in OBS_KEYS:
        low, high = box_bounds(k, p.q_min, p.q_max)
        assert np.array_equal(env.observation_space[k].low, low) and np.array_equal(env.observation_space[k].high, high)
    assert env.action_space.shape == (ACT_DIM,)
    obs, _ = env.reset(seed=3)
    state, goal = env.state, env.goal
    for k, entry in OBS_LAYOUT.items():
        src = state if entry.source == "state" else goal
        assert np.array_equal(obs[k], src[entry.source_slice].astype(np.float32)), k
    batched = BatchedArmEnv(1)
    flat = batched.reset([3])[0]
    for k in OBS_KEYS:
        assert np.array_equal(flat[OBS_SLICES[k]], obs[k]), k
