"""Every number of the schema has a lower and an upper bound, or a stated reason why not (issue 37, item 3).

The schema walk of ``tests/test_config_validation.py`` (every float key, each element of a list)
sets +1e300 and -1e300 on the smoke config: ``validate`` followed by
``armrepro.validation.check_bounds`` must refuse both, naming the key, unless the key is in
``bounds.CROSS_FIELD`` (bounded through another key, whose reason is stated there); every integer
refuses 10^15 the same way (``bounds.INT_CROSS_FIELD``). The conf files,
every reading and the values the stages use stay accepted.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from helpers import smoke
from test_config_validation import FLOAT_KEYS, INT_KEYS, _get, _set

from armrepro.__main__ import cli
from armrepro.config import Config, ConfigError, validate
from armrepro.validation import bounds
from armrepro.validation.bounds import check_bounds, reward_bound


def _check(c: Config) -> None:
    check_bounds(validate(c))


def _positions(value: object, depth: int) -> list[tuple[int, ...]]:
    """Every index path of a list nested ``depth`` deep (() for a scalar)."""
    if depth == 0:
        return [()]
    return [(i, *rest) for i, v in enumerate(value) for rest in _positions(v, depth - 1)]  # type: ignore[arg-type]


def _replaced(value: object, where: tuple[int, ...], x: float) -> object:
    if not where:
        return x
    out = list(value)  # type: ignore[call-overload]
    out[where[0]] = _replaced(out[where[0]], where[1:], x)
    return out


@pytest.fixture(scope="module")
def base() -> Config:
    return smoke()


CASES = [(key, where) for key, depth in FLOAT_KEYS for where in _positions(_get(smoke(), key), depth)]


@pytest.mark.parametrize("huge", [1e300, -1e300], ids=["+1e300", "-1e300"])
@pytest.mark.parametrize("key, where", CASES, ids=[f"{k}{list(w) if w else ''}" for k, w in CASES])
def test_every_float_has_both_bounds(base: Config, key: str, where: tuple[int, ...], huge: float) -> None:
    cfg = _set(base, key, _replaced(_get(base, key), where, huge))
    with pytest.raises(ConfigError) as err:
        _check(cfg)
    named = re.match(r"config key '([^']+)'", str(err.value))
    if key in bounds.CROSS_FIELD:
        assert named, err.value
    else:
        assert named and named[1] == key, err.value


INT_CASES = [(key, where) for key, depth in INT_KEYS for where in _positions(_get(smoke(), key), depth)]


@pytest.mark.parametrize("key, where", INT_CASES, ids=[f"{k}{list(w) if w else ''}" for k, w in INT_CASES])
def test_every_int_has_an_upper_bound(base: Config, key: str, where: tuple[int, ...]) -> None:
    """10^15 of anything (steps, buffer, batch, layer width, ...) is refused before it is allocated or run."""
    with pytest.raises(ConfigError) as err:
        _check(_set(base, key, _replaced(_get(base, key), where, 10**15)))
    named = re.match(r"config key '([^']+)'", str(err.value))
    assert named and (named[1] == key or key in bounds.INT_CROSS_FIELD), err.value


def test_too_many_layers_are_refused(base: Config) -> None:
    with pytest.raises(ConfigError, match="'algo.net_arch' must be at most 8 hidden layers"):
        _check(_set(base, "algo.net_arch", [8] * 9))
    _check(_set(base, "algo.net_arch", [1024] * 8))


def test_cross_field_keys_are_float_keys_with_reasons() -> None:
    floats = {k for k, _ in FLOAT_KEYS}
    assert set(bounds.CROSS_FIELD) <= floats
    assert all(len(why) > 20 for why in bounds.CROSS_FIELD.values())
    assert {b.key for b in (*bounds.BOUNDS, *bounds.HUMAN_BOUNDS)} <= floats
    ints = {k for k, _ in INT_KEYS}
    assert set(bounds.INT_CROSS_FIELD) <= ints and {b[0] for b in bounds.INT_BOUNDS} <= ints


@pytest.mark.parametrize("overrides", [
    [], ["algo=ddpg"], ["her=false"], ["profile=paper"], ["profile=quick"], ["strength=0.5"], ["strength=2.0"],
    ["backend=batched", "profile.n_seeds=256"], ["algo.gamma=1.0"], ["arm.height=1.6", "arm.body_mass=60"],
    *[[f"reading={r}"] for r in ("action-noise", "activation-15-50", "activation-50-66", "clamp-stops", "das3-hill",
                                 "euler-single-step", "eval-from-training", "joint-damping", "relabel-penalty",
                                 "reward-entry", "reward-replace", "shared-hparams", "soft-joint-limits")],
])
def test_conf_files_and_readings_are_within_bounds(overrides: list[str]) -> None:
    _check(smoke(*overrides))


def test_the_issues_values_are_refused(base: Config) -> None:
    """strength=1e8, 1e300, 1000 and 5, env.step_reward=-3.4e38, algo.learning_rate=1e30, arm.body_mass=1e30."""
    for key, value, pattern in [
        ("strength", 1e8, r"'strength' must be a finite number in \(0, 2\].*fraction of the able-bodied"),
        ("strength", 1e300, r"'strength' must be"), ("strength", 1000.0, r"'strength' must be"),
        ("strength", 5.0, r"'strength' must be"),
        ("env.step_reward", -3.4e38, r"'env.step_reward' must be a finite number in \[-1.63e\+16, 1.63e\+16\]"),
        ("algo.learning_rate", 1e30, r"'algo.learning_rate' must be a finite number in \(0, 1\]"),
        ("arm.body_mass", 1e30, r"'arm.body_mass' must be a finite number in \[20, 650\] \[kg\]"),
    ]:
        with pytest.raises(ConfigError, match=pattern):
            _check(_set(base, key, value))


def test_the_reward_bound_keeps_a_critics_float32_loss_finite(base: Config) -> None:
    """At the bound, (|r| H)^2 x batch stays below float32's largest; the paper's rewards are far inside."""
    b = reward_bound(base)
    horizon = min(1 / (1 - base.algo.gamma), base.profile.total_timesteps)
    assert (b * horizon) ** 2 * base.algo.batch_size <= 3.4028234663852886e38 * (1 + 1e-9)
    assert b > 1e12
    assert reward_bound(_set(base, "algo.gamma", 1.0)) < b  # gamma = 1: the horizon is the whole training
    _check(_set(base, "env.step_reward", -0.5 * b))
    with pytest.raises(ConfigError, match="'env.target_reward'"):
        _check(_set(base, "env.target_reward", 2 * b))


def test_another_arm_lifts_only_the_anthropometric_bounds(base: Config, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(bounds.OTHER_ARM_ENV, "1")
    _check(_set(_set(base, "arm.body_mass", 2000.0), "arm.f_max", [20000.0] * 6))
    with pytest.raises(ConfigError, match="'strength'"):
        _check(_set(base, "strength", 5.0))


@pytest.fixture
def _hydra_state(hydra_state: None) -> None:
    """The shared ``hydra_state`` fixture (conftest.py)."""


@pytest.mark.timeout(120)
@pytest.mark.usefixtures("_hydra_state")
@pytest.mark.parametrize("override, key", [
    ("strength=1e8", "strength"), ("strength=5", "strength"), ("env.step_reward=-3.4e38", "env.step_reward"),
    ("algo.learning_rate=1e30", "algo.learning_rate"), ("arm.body_mass=1e30", "arm.body_mass"),
    ("arm.f_max=[1,1,1,1,1,1e6]", "arm.f_max"), ("arm.limit_solimp=[0.9,0.95,10.0,0.5,2]", "arm.limit_solimp"),
    ("arm.endpoint_from_elbow=0.5", "arm.endpoint_from_elbow"),
    ("algo.target_policy_noise=1e9", "algo.target_policy_noise"),
])
def test_the_command_line_refuses_with_one_line(override: str, key: str, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        cli(["profile=smoke", f"out_root={tmp_path / 'runs'}", override])
    err = capsys.readouterr().err
    assert exit_.value.code == 1 and err.count("\n") == 1 and f"config key '{key}' must" in err, err
    assert "Traceback" not in err
    assert list(tmp_path.rglob("*")) == []
