"""Readings (conf/reading/): each composes, changes exactly what it names, and names its runs' directory."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from armrepro.config import compose_config
from armrepro.runs.identity import (active_readings, claim_variant, config_hash, flatten, result_dict, run_dir_of,
                                    variant_of)

READINGS = Path(__file__).resolve().parents[1] / "conf" / "reading"
#: reading -> the result settings it changes, for DDPG with HER (the condition every reading applies to)
EXPECTED: dict[str, dict[str, object]] = {
    "baseline": {},
    "shared-hparams": {"algo.tau": 0.005},
    "reward-replace": {"env.reward_mode": "replace"},
    "reward-entry": {"env.reward_mode": "entry"},
    "relabel-penalty": {"her.relabel_penalty": True},
    "euler-single-step": {"env.n_sub": 1},
    "activation-15-50": {"arm.t_act": 0.015, "arm.t_deact": 0.05},
    "activation-50-66": {"arm.t_act": 0.05, "arm.t_deact": 0.066},
    "das3-hill": {"arm.fl_width": 0.56, "arm.fv_g_max": 1.5},
    "joint-damping": {"arm.joint_damping": 1.0},
    "soft-joint-limits": {"arm.joint_stops": "soft"},
    "clamp-stops": {"arm.joint_stops": "clamp"},
    "eval-from-training": {"evaluation.start": "training"},
    "action-noise": {"algo.action_noise_std": 0.2},
}


def settings(*overrides: str) -> dict[str, object]:
    return flatten(result_dict(compose_config(["profile=smoke", *overrides])))


def diff(a: dict[str, object], b: dict[str, object]) -> dict[str, object]:
    return {k: b.get(k) for k in set(a) | set(b) if a.get(k) != b.get(k)}


def test_every_reading_file_is_tested_and_quotes_its_basis() -> None:
    files = sorted(p.stem for p in READINGS.glob("*.yaml"))
    assert files == sorted(EXPECTED), "add the new reading to EXPECTED"
    for p in READINGS.glob("*.yaml"):
        text = p.read_text()
        assert text.startswith("# @package _global_\n") and f'# Reading "{p.stem}"' in text
        assert f"  {p.stem}: true" in text  # it records its own name in readings


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_reading_changes_exactly_what_it_names(name: str) -> None:
    base = settings("algo=ddpg", "her=true")
    got = settings("algo=ddpg", "her=true", f"reading={name}")
    assert diff(base, got) == EXPECTED[name]
    assert compose_config(["profile=smoke", f"reading={name}"]).readings == {name: True}


def test_readings_combine_into_the_union_of_their_changes() -> None:
    base = settings("algo=ddpg", "her=true")
    got = settings("algo=ddpg", "her=true", "reading=[shared-hparams,reward-replace,das3-hill]")
    assert diff(base, got) == {**EXPECTED["shared-hparams"], **EXPECTED["reward-replace"], **EXPECTED["das3-hill"]}


def test_a_reading_that_changes_nothing_for_a_condition_leaves_its_runs_the_baselines() -> None:
    for reading, overrides in (("shared-hparams", ["algo=td3"]), ("relabel-penalty", ["her=false"]),
                               ("baseline", [])):
        plain = compose_config(["profile=smoke", *overrides])
        read = compose_config(["profile=smoke", *overrides, f"reading={reading}"])
        assert active_readings(read) == ()
        assert config_hash(read) == config_hash(plain) and run_dir_of(read) == run_dir_of(plain)


def test_runs_of_a_reading_live_in_its_own_directory(tmp_path: Path) -> None:
    c = compose_config(["profile=smoke", "algo=ddpg", "her=true", "reading=[reward-replace,shared-hparams]",
                        f"out_root={tmp_path}"])
    v = variant_of(c)
    assert v.name == "reading=reward-replace+shared-hparams" and v.readings == ("reward-replace", "shared-hparams")
    assert run_dir_of(c) == tmp_path / "batched" / v.name / "algo=ddpg/her=True/strength=1.0/seed=0"
    claim_variant(c)
    record = json.loads((tmp_path / "batched" / v.name / "variant.json").read_text())
    assert record["readings"] == ["reward-replace", "shared-hparams"] and record["extra"] == {}
    # TD3 under the same two readings: only reward-replace changes it, so another directory
    t = compose_config(["profile=smoke", "algo=td3", "her=true", "reading=[reward-replace,shared-hparams]"])
    assert variant_of(t).name == "reading=reward-replace"


def test_a_setting_beyond_the_readings_extends_the_name() -> None:
    c = compose_config(["profile=smoke", "reading=reward-replace", "env.target_radius=0.05"])
    assert variant_of(c).name == "reading=reward-replace,env.target_radius=0.05"


def test_her_only_settings_do_not_change_a_run_without_her() -> None:
    plain = compose_config(["profile=smoke", "her=false"])
    other = compose_config(["profile=smoke", "her=false", "her.n_sampled_goal=8", "her.relabel_penalty=true"])
    assert config_hash(plain) == config_hash(other) and variant_of(other).name is None
    assert config_hash(compose_config(["profile=smoke", "her=true", "her.n_sampled_goal=8"])) != \
        config_hash(compose_config(["profile=smoke", "her=true"]))


def test_an_unknown_reading_is_refused_with_the_closest_name() -> None:
    from armrepro.cli.overrides import check_overrides
    from armrepro.config import ConfigError

    with pytest.raises(ConfigError, match="unknown choice 'shared-hparms' for config group 'reading'; did you "
                                          "mean 'shared-hparams'"):
        check_overrides(["reading=[reward-replace,shared-hparms]"])
    check_overrides(["reading=[reward-replace,shared-hparams]"])  # valid lists pass


def test_stages_take_readings_as_one_override() -> None:
    from armrepro.stages.common import add_study_args
    from armrepro.stages.defaults import StageParser

    ap = StageParser("python -m armrepro.stages.x", "test", ("profile",), [])
    add_study_args(ap)
    a = ap.parse_args(["--reading", "shared-hparams", "--override", "env.n_sub=10", "--reading", "das3-hill"])
    assert a.override == ["env.n_sub=10", "reading=[shared-hparams,das3-hill]"]


def test_a_readings_study_is_named_by_its_readings_though_some_runs_are_the_baselines() -> None:
    from armrepro.study.expand import expand_grid, study_variant

    grid = expand_grid("smoke", ["reading=[shared-hparams]"])
    assert {variant_of(r.config).name for r in grid} == {None, "reading=shared-hparams"}  # TD3: the baseline's
    assert study_variant(grid) == "reading=shared-hparams"
    assert study_variant(expand_grid("smoke", ["reading=baseline"])) is None
