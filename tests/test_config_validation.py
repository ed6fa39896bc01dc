"""Config validation: a bad value is rejected before any file is written, naming its key and range.

* :data:`BAD` (every group): each case runs ``python -m armrepro``'s own function
  (``armrepro.__main__.cli``) in this process, in an empty working directory with ``out_root``
  inside it. The run must stop with exit status 1 and a message naming the key (no traceback),
  and leave that directory empty; a case that validation let through would start training instead.
* Every float (nan, inf, -inf) and every int (-2) of the schema, lists included, through
  :func:`armrepro.config.validate` directly; the conf files and the edges of the ranges pass.
* ``slow``: the same through ``python -m armrepro`` subprocesses, one of them a ``-m`` sweep.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import types
import typing
from collections.abc import Iterator
from dataclasses import fields, is_dataclass, replace
from pathlib import Path
from typing import Any

import pytest
import yaml
from helpers import smoke

from armrepro.__main__ import cli
from armrepro.arm import ArmParams
from armrepro.config import Config, ConfigError, validate
from armrepro.runs import layout
from armrepro.runs.artifacts import to_yaml
from armrepro.runs.controller import load_run_config


def _rows(first: str) -> str:
    """``arm.moment_arms`` with its first row replaced (floats: OmegaConf refuses ints in nested lists)."""
    rest = ",".join(f"[{a!r},{b!r}]" for a, b in ArmParams().moment_arms[1:])
    return f"arm.moment_arms=[{first},{rest}]"


#: (group, overrides separated by spaces, the key the message must name); on top of profile=smoke
BAD: list[tuple[str, str, str]] = [
    # top level
    ("top", "strength=inf", "strength"),
    ("top", "seed=-1", "seed"),
    ("top", "seed=4294967296", "seed"),  # beyond numpy's seeding range
    ("top", "torch_threads=0", "torch_threads"),
    ("top", "out_root=''", "out_root"),
    # env
    ("env", "env.step_reward=nan", "env.step_reward"),
    ("env", "env.target_reward=inf", "env.target_reward"),
    ("env", "env.timeout=inf", "env.timeout"),
    ("env", "env.timeout=0.03", "env.timeout"),  # 1.5 control steps
    ("env", "env.timeout=10.0", "env.timeout"),  # longer than the whole smoke run (8 s)
    ("env", "env.dwell=0.05", "env.dwell"),
    ("env", "env.target_radius=1e9", "env.target_radius"),
    ("env", "env.activation_weight=-0.1", "env.activation_weight"),
    ("env", "env.goal_low=-0.5", "env.goal_low"),  # below the joint limits
    ("env", "env.goal_low=1.6", "env.goal_low"),  # above env.goal_high
    # profile
    ("profile", "profile.total_timesteps=250", "profile.total_timesteps"),
    ("profile", "profile.eval_every=-100", "profile.eval_every"),
    ("profile", "profile.n_seeds=0", "profile.n_seeds"),
    ("profile", "profile.name=a/b", "profile.name"),
    # algo
    ("algo", "algo.gamma=nan", "algo.gamma"),
    ("algo", "algo.tau=0", "algo.tau"),
    ("algo", "algo.learning_rate=inf", "algo.learning_rate"),
    ("algo", "algo.random_exploration=1.5", "algo.random_exploration"),
    ("algo", "algo.gradient_steps=0", "algo.gradient_steps"),
    ("algo", "algo.net_arch=[64,0]", "algo.net_arch"),
    ("algo", "algo=ppo", "algo"),
    # fidelity
    ("fidelity", "algo.fidelity.obs_clip=0", "algo.fidelity.obs_clip"),
    ("fidelity", "algo.fidelity.tf_init=maybe", "algo.fidelity.tf_init"),
    # her
    ("her", "her.n_sampled_goal=0", "her.n_sampled_goal"),
    ("her", "her.relabel_penalty=true her.copy_info_dict=false", "her.copy_info_dict"),
    ("her", "her.goal_selection_strategy=random", "her.goal_selection_strategy"),
    # arm
    ("arm", "arm.q_min=[2.0,2.0]", "arm.q_min"),  # the goal range 20..90 deg leaves the joint limits
    ("arm", "arm.q_min=[0.0,3.0]", "arm.q_min"),  # above the elbow's q_max
    ("arm", "arm.q_max=[4.0,2.79]", "arm.q_max"),  # beyond half a turn
    ("arm", "arm.q_min=[0.0]", "arm.q_min"),
    ("arm", "arm.f_max=[1,1,1,1,1,nan]", "arm.f_max"),
    ("arm", _rows("[5.0,0.0]"), "arm.moment_arms"),  # longer than the arm
    ("arm", "arm.dt=0.03", "arm.dt"),  # env.timeout 1 s is no whole number of 30 ms steps
    ("arm", "arm.fv_g_max=1.0", "arm.fv_g_max"),
    ("arm", "arm.limit_timeconst=-0.02", "arm.limit_timeconst"),
    ("arm", "arm.limit_timeconst=0", "arm.limit_timeconst"),
    ("arm", "arm.joint_stops=hard", "arm.joint_stops"),
    ("arm", "arm.limit_solimp=[0.95,0.9,0.001,0.5,2]", "arm.limit_solimp"),  # d_min above d_max
    ("arm", "arm.limit_solimp=[0.9,0.95,0.001]", "arm.limit_solimp"),
    # backend / algo / her combinations
    ("combination", "algo=ddpg algo.policy_delay=2", "algo.policy_delay"),
    ("combination", "algo=ddpg algo.n_critics=2", "algo.n_critics"),
    # HER: a 150-step reach does not end before DDPG's first training phase at step 100
    ("combination", "backend=batched algo=ddpg her=true env.timeout=3.0", "env.timeout"),
    ("combination", "backend=batched seed=-1", "seed"),
    ("combination", "backend=gpu", "backend"),
    # typos and unknown keys
    ("typo", "strenght=0.5", "strenght"),
    ("typo", "+algo.tua=0.1", "algo.tua"),
    ("typo", "env.target_raduis=0.05", "env.target_raduis"),
    ("typo", "+arm.strength=0.5", "arm.strength"),  # strength is the top-level key
    # wrong types
    ("type", "seed=1.5", "seed"),
    ("type", "strength=strong", "strength"),
    ("type", "env.n_sub=2.5", "env.n_sub"),
    ("type", "arm.t_act=fast", "arm.t_act"),
    ("type", "progress_bar=maybe", "progress_bar"),
]
GROUPS = {"top", "env", "profile", "algo", "fidelity", "her", "arm", "combination", "typo", "type"}


@pytest.fixture(autouse=True)
def _hydra_state(hydra_state: None) -> None:
    """Every test here: the shared ``hydra_state`` fixture (conftest.py)."""


@pytest.fixture
def _one_composition(monkeypatch: pytest.MonkeyPatch) -> None:
    """Halve the cost of an in-process run: Hydra composes the config once more only to read ``hydra.mode``
    (``Hydra.get_mode``, which returns None on any error; our conf sets no mode). Returning None makes
    the app run in RUN mode, as it does anyway; the subprocess tests below run the unpatched CLI."""
    from hydra._internal.hydra import Hydra

    monkeypatch.setattr(Hydra, "get_mode", lambda self, config_name, overrides: None)


def test_table_covers_every_group() -> None:
    assert len(BAD) >= 40 and {g for g, _, _ in BAD} == GROUPS
    assert len({ov for _, ov, _ in BAD}) == len(BAD)


@pytest.mark.timeout(120)
@pytest.mark.usefixtures("_one_composition")
@pytest.mark.parametrize("group, overrides, key", BAD, ids=[ov for _, ov, _ in BAD])
def test_bad_override_is_rejected_before_any_file(group: str, overrides: str, key: str, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        root = [] if "out_root=" in overrides else [f"out_root={tmp_path / 'runs'}"]  # a key given twice is refused
        cli(["profile=smoke", *root, *overrides.split()])
    err = capsys.readouterr().err
    assert exit_.value.code == 1, err
    assert key in err and "Traceback" not in err, err
    # the allowed values: our range, Hydra's type, the group's choices, or the closest known key
    assert any(w in err for w in ("must be", "full_key", "choices:", "did you mean")), err
    if "config key '" in err and "unknown config key" not in err:
        assert " must be " in err.split("config key '", 1)[1], err
    assert sorted(p.name for p in tmp_path.rglob("*")) == []


# --- every number of the schema, through validate() -------------------------------------------
def _set(obj: Any, key: str, value: Any) -> Any:
    """A copy of the config dataclass ``obj`` with the dotted ``key`` set to ``value``."""
    head, _, rest = key.partition(".")
    return replace(obj, **{head: _set(getattr(obj, head), rest, value) if rest else value})


def _get(obj: Any, key: str) -> Any:
    """The value of the dotted ``key`` of the config dataclass ``obj``."""
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _leaves(cls: type, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted key, type hint) of every non-dataclass field under the dataclass ``cls``."""
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        hint = hints[f.name]
        if is_dataclass(hint):
            yield from _leaves(hint, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name, hint


def _bare(hint: Any) -> Any:
    """``Optional[X]`` -> ``X``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
    return hint


def _with_first(value: Any, depth: int, x: Any) -> Any:
    """``value`` (a list, nested ``depth`` deep) with its first element replaced by ``x``."""
    value = list(value)
    value[0] = _with_first(value[0], depth - 1, x) if depth > 1 else x
    return value


def _numeric_keys(kind: type) -> list[tuple[str, int]]:
    """(key, list depth) of every ``kind`` (float or int) value of the schema, lists included."""
    out = []
    for key, hint in _leaves(Config):
        hint, depth = _bare(hint), 0
        while typing.get_origin(hint) is list:
            hint, depth = typing.get_args(hint)[0], depth + 1
        if hint is kind:
            out.append((key, depth))
    return out


FLOAT_KEYS = _numeric_keys(float)
INT_KEYS = _numeric_keys(int)


def test_the_schema_walk_finds_every_group() -> None:
    groups = {k.split(".")[0] for k, _ in FLOAT_KEYS + INT_KEYS}
    assert groups == {"strength", "seed", "torch_threads", "env", "profile", "algo", "her", "arm"}
    assert ("algo.fidelity.obs_clip", 0) in FLOAT_KEYS and ("arm.moment_arms", 2) in FLOAT_KEYS
    assert len(FLOAT_KEYS) >= 35 and len(INT_KEYS) >= 15


@pytest.fixture(scope="module")
def base() -> Config:
    """The smoke config (td3, HER): every key is read, her.n_sampled_goal included."""
    return smoke()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("key, depth", FLOAT_KEYS, ids=[k for k, _ in FLOAT_KEYS])
def test_every_float_rejects_non_finite(base: Config, key: str, depth: int, bad: float) -> None:
    value = bad if depth == 0 else _with_first(_get(base, key), depth, bad)
    with pytest.raises(ConfigError, match=rf"config key '{re.escape(key)}' must be "):
        validate(_set(base, key, value))


@pytest.mark.parametrize("key, depth", INT_KEYS, ids=[k for k, _ in INT_KEYS])
def test_every_int_rejects_minus_two(base: Config, key: str, depth: int) -> None:
    value = -2 if depth == 0 else _with_first(_get(base, key), depth, -2)
    with pytest.raises(ConfigError, match=rf"config key '{re.escape(key)}' must be "):
        validate(_set(base, key, value))



def test_messages_state_the_bound_and_the_unit(base: Config) -> None:
    """The issue's cases: each message names the key, the allowed range (with its unit) and the value."""
    reach = ArmParams().upper_arm_length + ArmParams().endpoint_from_elbow
    cases = [
        ("env.timeout", math.inf,
         r"config key 'env.timeout' must be a finite number in \[0.02, 8\] \[s\].*got inf"),
        ("env.step_reward", math.nan,
         r"config key 'env.step_reward' must be a finite number in \[-3.403e\+38, 3.403e\+38\].*got nan"),
        ("strength", math.inf, r"config key 'strength' must be a finite number > 0.*got inf"),
        ("arm.q_min", [2.0, 2.0],
         r"config key 'env.goal_low' must be a finite number >= 2 \[rad\].*arm.q_min=\[2.0, 2.0\]"),
        ("env.target_radius", 1e9,
         (rf"config key 'env.target_radius' must be a finite number in \(0, {reach:.4g}\) \[m\]"
          r".*got 1000000000.0")),
        ("seed", -1, r"config key 'seed' must be an integer in \[0, 4294967295\].*got -1"),
    ]
    for key, value, pattern in cases:
        with pytest.raises(ConfigError, match=pattern):
            validate(_set(base, key, value))


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
@pytest.mark.parametrize("her", ["true", "false"])
def test_conf_files_and_range_edges_are_accepted(algo: str, her: str) -> None:
    """The smoke profile (the smallest budget) with each algorithm and HER, both backends, and the edges."""
    c = smoke(f"algo={algo}", f"her={her}")
    reach = ArmParams().upper_arm_length + ArmParams().endpoint_from_elbow
    edges: list[dict[str, Any]] = [
        {"backend": "batched", "strength": 0.5},
        # values the repository's stages and tests use
        *[{"env.target_radius": r} for r in (0.075, 0.05, 0.025, 0.0125, 0.00625, 0.15)],
        {"arm.t_act": 0.02, "arm.height": 1.6}, {"profile.total_timesteps": 200, "profile.eval_every": 100},
        # the edges of the ranges
        {"env.target_radius": reach * (1 - 1e-9)}, {"env.dwell": 1.0}, {"env.dwell": 0.0},
        {"env.timeout": 0.02, "env.dwell": 0.02}, {"algo.gamma": 1.0}, {"algo.tau": 1.0},
        {"algo.random_exploration": 0.0}, {"algo.random_exploration": 1.0}, {"algo.gradient_steps": -1},
        {"algo.fidelity.obs_clip": None}, {"seed": 2**32 - 1}, {"env.activation_weight": 0.0},
        {"env.goal_low": 0.0, "env.goal_high": math.radians(140)}, {"arm.pee_cap": 0.0},
        {"arm.q_min": [-math.pi, -1.0], "arm.q_max": [math.pi, math.pi]}, {"her.buffer_size": None},
        {"algo.learning_starts": 150, "env.timeout": 3.0},  # HER: the first reach ends at step 150 < 200
    ]
    if her == "false":
        edges += [{"env.timeout": 8.0}]  # one reach = the whole smoke run
    for edge in edges:
        cfg = c
        for key, value in edge.items():
            cfg = _set(cfg, key, value)
        assert validate(cfg) is cfg, edge


def test_validate_rejects_configs_built_in_code_and_stored_ones(tmp_path: Path) -> None:
    """The same checks run on a Config built in Python and on a run's config.yaml (what the stages load)."""
    c = smoke()
    with pytest.raises(ConfigError, match="config key 'strength'.*got '1.0'"):
        validate(replace(c, strength="1.0"))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="config key 'env.n_sub' must be an integer"):
        validate(_set(c, "env.n_sub", True))
    run = tmp_path / "run"
    run.mkdir()
    (run / layout.CONFIG_FILE).write_text(to_yaml(c))
    assert load_run_config(run) == c
    text = yaml.safe_load((run / layout.CONFIG_FILE).read_text())
    text["env"]["target_reward"] = math.inf
    (run / layout.CONFIG_FILE).write_text(yaml.safe_dump(text))
    with pytest.raises(ConfigError, match="config key 'env.target_reward'"):
        load_run_config(run)


# --- the command line, end to end -------------------------------------------------------------
def _armrepro(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """``python -m armrepro *args`` in ``cwd`` (its exit status is for the caller to check)."""
    return subprocess.run([sys.executable, "-m", "armrepro", *args], cwd=cwd, capture_output=True, text=True,
                          check=False, timeout=120)


@pytest.mark.slow
@pytest.mark.timeout(240)
@pytest.mark.parametrize("override, key", [
    ("seed=-1", "seed"), ("strength=inf", "strength"), ("env.timeout=inf", "env.timeout"),
    ("arm.q_min=[2.0,2.0]", "arm.q_min"), ("env.target_radius=1e9", "env.target_radius")])
def test_cli_rejects_without_traceback_or_files(override: str, key: str, tmp_path: Path) -> None:
    res = _armrepro(tmp_path, "profile=smoke", f"out_root={tmp_path / 'runs' / 'x'}", override)
    assert res.returncode == 1 and key in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert list(tmp_path.rglob("*")) == []


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_sweep_of_bad_values_writes_nothing(tmp_path: Path) -> None:
    """-m: a swept value that a job would refuse is refused before Hydra's sweeper writes multirun.yaml."""
    root = tmp_path / "runs"
    res = _armrepro(tmp_path, "-m", "hydra/launcher=basic", "profile=smoke", f"out_root={root}", "algo=ddpg",
                    'her="false"', "strength=1.0", "seed=0", "env.step_reward=nan,-inf")
    assert res.returncode == 1 and "config key 'env.step_reward'" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr
    assert list(tmp_path.rglob("*")) == []


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_sweep_whose_jobs_refuse_their_config_writes_only_hydras_multirun_files(tmp_path: Path) -> None:
    """-m: a config that only the job composes (here ddpg with TD3's policy delay) fails in the job; Hydra's
    sweeper has written multirun.yaml into out_root first, and no job writes a file of its own."""
    root = tmp_path / "runs"
    res = _armrepro(tmp_path, "-m", "hydra/launcher=basic", "profile=smoke", f"out_root={root}", "algo=ddpg",
                    'her="false"', "strength=1.0", "seed=0", "algo.policy_delay=2")
    assert res.returncode == 1 and "config key 'algo.policy_delay'" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr
    # and its multirun.log (Hydra's per-job listing, kept off the console)
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == [
        "runs", "runs/multirun.log", "runs/multirun.yaml"]
