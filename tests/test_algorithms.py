"""The algorithm registry: one table that the config, training, the batched backend and the report read."""

from __future__ import annotations

import dataclasses

import pytest

from armrepro import algorithms
from armrepro.algorithms import ALGORITHMS, condition_colors, condition_label
from armrepro.config import AlgoName, Backend, compose_config, validate


def test_config_choices_are_the_registry():
    assert sorted(a.value for a in AlgoName) == sorted(ALGORITHMS)
    with pytest.raises(Exception, match="ppo"):
        compose_config(["algo=ppo"])


def test_labels_and_colours_come_from_the_registry():
    assert [condition_label(a, h) for a in ("ddpg", "td3", "sac") for h in (False, True)] == \
        ["DDPG", "DDPG-HER", "TD3", "TD3-HER", "SAC", "SAC-HER"]
    assert condition_colors() == {"DDPG": "#2ca02c", "DDPG-HER": "#ff7f0e", "TD3": "#1f77b4", "TD3-HER": "#d62728",
                                  "SAC": "#bcbd22", "SAC-HER": "#7f7f7f"}
    from armrepro.report.figures import COLORS
    from armrepro.runs.layout import RunKey

    assert COLORS == condition_colors()
    assert RunKey("td3", True, 1.0, 0).condition == "TD3-HER"
    with pytest.raises(ValueError, match="unknown algorithm 'ppo'.*known: \\['ddpg', 'sac', 'td3'\\]"):
        algorithms.get("ppo")


def test_sb3_classes_and_kwargs_come_from_the_registry():
    from armrepro.rl.algos import ALGOS, SB2DDPG, SB2SAC, SB2TD3
    from armrepro.rl.build import model_kwargs

    assert ALGOS == {"ddpg": SB2DDPG, "td3": SB2TD3, "sac": SB2SAC}
    td3, ddpg = compose_config(["algo=td3"]), compose_config(["algo=ddpg"])
    assert {"policy_delay", "target_policy_noise", "target_noise_clip"} <= set(model_kwargs(td3))
    assert not {"policy_delay", "target_policy_noise", "target_noise_clip"} & set(model_kwargs(ddpg))
    assert model_kwargs(td3)["policy_delay"] == td3.algo.policy_delay == 2


def test_optional_fields_and_own_kwargs_come_from_the_registry(monkeypatch):
    """What only some algorithms take: the row requires its optional fields and names its algo.kwargs."""
    from armrepro.cli.overrides import check_overrides
    from armrepro.config import ConfigError
    from armrepro.rl.build import model_kwargs

    td3 = compose_config(["algo=td3", "backend=sb3"])
    assert td3.algo.kwargs == {} and algorithms.kwarg_names() == sorted(
        {n for a in ALGORITHMS.values() for n in a.own_kwargs})
    with pytest.raises(ConfigError, match="'algo.policy_delay' must be set for td3"):
        validate(dataclasses.replace(td3, algo=dataclasses.replace(td3.algo, policy_delay=None)))
    with pytest.raises(ConfigError, match="'algo.kwargs.foo' is not a keyword argument of td3"):
        validate(dataclasses.replace(td3, algo=dataclasses.replace(td3.algo, kwargs={"foo": 1})))
    # a row that takes an own keyword argument: the config requires it, the SB3 class gets it as it is
    monkeypatch.setitem(ALGORITHMS, "td3", dataclasses.replace(ALGORITHMS["td3"], own_kwargs=("foo",)))
    with pytest.raises(ConfigError, match="'algo.kwargs.foo' must be set for td3"):
        validate(td3)
    with_foo = dataclasses.replace(td3, algo=dataclasses.replace(td3.algo, kwargs={"foo": 0.5}))
    assert validate(with_foo) is with_foo and model_kwargs(with_foo)["foo"] == 0.5
    check_overrides(["algo.kwargs.foo=1"])  # every row's own keyword arguments are keys of the config
    with pytest.raises(ConfigError, match="did you mean 'algo.kwargs.foo'"):
        check_overrides(["algo.kwargs.fooo=1"])


def test_an_empty_algo_kwargs_is_no_part_of_the_hash():
    from armrepro.runs.identity import config_dict, result_dict

    td3 = compose_config(["algo=td3", "backend=sb3"])
    assert config_dict(td3)["algo"]["kwargs"] == {} and "kwargs" not in result_dict(td3)["algo"]
    assert len(result_dict(td3)["algo"]) == 19  # the fields every published run's hash covers


def test_batched_backend_supports_exactly_the_rows_marked_batched():
    from armrepro.batched.update import SUPPORTED, require_supported

    assert sorted(SUPPORTED) == sorted(algorithms.batched_names())
    with pytest.raises(ValueError, match="not algorithm 'sac'"):
        require_supported("sac")


def test_batched_with_an_unsupported_algorithm_fails_at_composition_naming_it(monkeypatch):
    cfg = compose_config(["algo=td3", "backend=batched"])  # supported: composes
    monkeypatch.setitem(ALGORITHMS, "td3", dataclasses.replace(ALGORITHMS["td3"], batched=False))
    with pytest.raises(ValueError, match="algo.name.*not implemented by backend=batched.*'td3'"):
        validate(cfg)
    validate(dataclasses.replace(cfg, backend=Backend.sb3))  # the sb3 backend still takes it


def test_a_run_of_an_algorithm_the_default_backend_rejects_has_its_directory(monkeypatch):
    """The variant of a run compares it with its defaults composed for its own backend (not the default one)."""
    from armrepro.runs import identity

    cfg = compose_config(["algo=td3", "backend=sb3", "profile=smoke"])
    identity._defaults_flat.cache_clear()
    monkeypatch.setitem(ALGORITHMS, "td3", dataclasses.replace(ALGORITHMS["td3"], batched=False))
    try:
        assert identity.variant_of(cfg).name is None
        assert identity.run_dir_of(cfg).parts[-5] == "sb3"
    finally:
        identity._defaults_flat.cache_clear()
