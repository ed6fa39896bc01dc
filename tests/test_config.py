"""Config schemas, Hydra composition (Compose API only), validation errors and packaging."""

from __future__ import annotations

import importlib.resources
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf

from armrepro.config import (
    AlgoName,
    Config,
    GoalSelection,
    RewardMode,
    compose_config,
    env_kwargs,
    normalize_overrides,
    to_config,
)

ROOT = Path(__file__).resolve().parents[1]


def _compose_raw(overrides: list[str], hydra_node: bool = False):
    with initialize_config_module("armrepro.conf", version_base="1.3"):
        return compose("config", overrides=overrides, return_hydra_config=hydra_node)


def _chain(err: BaseException) -> str:
    """Message of an exception and all its causes (Hydra wraps OmegaConf's errors)."""
    parts = []
    while err is not None:
        parts.append(str(err))
        err = err.__cause__ or err.__context__
    return "\n".join(parts)


# --- defaults and groups ------------------------------------------------------------------------
def test_default_config_is_typed_td3_her_quick() -> None:
    c = compose_config([])
    assert isinstance(c, Config)
    assert c.algo.name == AlgoName.td3 and c.her.enabled is True and c.profile.name == "quick"
    assert isinstance(c.strength, float) and c.seed == 0 and c.torch_threads == 1
    assert c.progress_bar is None and c.out_root == "outputs/runs/quick"  # one root per profile
    assert c.env.reward_mode == RewardMode.additive and c.env.target_radius == 0.075


def test_training_and_the_pipeline_default_to_the_same_profile() -> None:
    """A bare `python -m armrepro` trains the profile a bare `dvc repro` uses (params.yaml as committed)."""
    from helpers import committed_params

    params = committed_params()
    assert compose_config([]).profile.name == params["profile"] == "quick"


def test_algo_values_follow_sb2_defaults() -> None:
    d = compose_config(["algo=ddpg"]).algo
    assert (d.actor_lr, d.critic_lr, d.tau, d.batch_size, d.train_freq, d.gradient_steps) == (
        1e-4, 1e-3, 0.001, 128, 100, 50)
    assert (d.learning_starts, d.policy_delay, d.n_critics, d.random_exploration) == (0, 1, 1, 0.3)
    assert d.fidelity.obs_clip == 5.0 and d.fidelity.critic_action_after_first_layer and d.fidelity.tf_init
    t = compose_config(["algo=td3"]).algo
    assert (t.learning_rate, t.actor_lr, t.critic_lr, t.tau, t.gradient_steps, t.learning_starts) == (
        3e-4, None, None, 0.005, 100, 100)
    assert (t.policy_delay, t.target_policy_noise, t.target_noise_clip, t.n_critics) == (2, 0.2, 0.5, 2)
    assert t.fidelity.obs_clip is None and not t.fidelity.critic_action_after_first_layer
    assert d.net_arch == t.net_arch == [64, 64]


def test_her_true_false_on_the_command_line() -> None:
    # Hydra parses a bare true/false as a bool, which a group choice may not be:
    with pytest.raises(ValueError, match="Config group override must be a string"):
        _compose_raw(["her=false"])
    assert normalize_overrides(["her=true,False", "-m", "her.enabled=true", "algo=ddpg"]) == [
        'her="true","false"', "-m", "her.enabled=true", "algo=ddpg"]
    on, off = compose_config(["her=true"]).her, compose_config(["her=false"]).her
    assert on.enabled and on.buffer_size == 10_000 and on.n_sampled_goal == 4 and on.sb2_compat
    assert on.goal_selection_strategy == GoalSelection.future and on.copy_info_dict
    assert not on.relabel_penalty  # SB2 2.10.0: relabelled rewards carry no activation penalty
    assert not off.enabled and off.buffer_size is None
    assert on.handle_timeout_termination is False and off.handle_timeout_termination is False
    assert compose_config(['her="false"']).her.enabled is False  # quoted form works without the shim


#: AlgoConf's optional fields: what only some algorithms take (the registry names them: sb3_kwargs, own_kwargs)
ALGO_OPTIONAL = {"actor_lr", "critic_lr", "policy_delay", "target_policy_noise", "target_noise_clip", "kwargs"}


@pytest.mark.parametrize("group, schema", [("algo", "AlgoConf"), ("her", "HerConf")])
def test_algo_and_her_yaml_set_every_field(group: str, schema: str) -> None:
    """YAML is the only source of algo / HER values: the fields every algorithm has have no defaults to fall
    back on; only the fields some algorithms take are optional, and DDPG's and TD3's YAML set every one of those."""
    import dataclasses

    import armrepro.config as config

    conf = importlib.resources.files("armrepro.conf").joinpath(group)
    cls = getattr(config, schema)
    names = {f.name for f in dataclasses.fields(cls)}
    node = OmegaConf.structured(cls)
    required = {f.name for f in dataclasses.fields(cls) if OmegaConf.is_missing(node, f.name)}
    assert names - required == (ALGO_OPTIONAL if group == "algo" else set())
    for yaml_file in (p for p in conf.iterdir() if p.name.endswith(".yaml")):
        values = OmegaConf.create(yaml_file.read_text())
        assert required <= set(values) <= names, yaml_file.name
        if group == "algo":
            assert set(values.fidelity) == {f.name for f in dataclasses.fields(config.FidelityConf)}
            if yaml_file.name in ("ddpg.yaml", "td3.yaml"):  # their runs' hashes cover all 19 (no kwargs)
                assert set(values) == names - {"kwargs"}, yaml_file.name


@pytest.mark.parametrize(
    "name, steps, every, reaches, seeds",
    [("paper", 100_000, 15_000, 100, 32), ("quick", 10_000, 2_500, 50, 4), ("smoke", 400, 200, 3, 2)],
)
def test_profiles(name: str, steps: int, every: int, reaches: int, seeds: int) -> None:
    p = compose_config([f"profile={name}"]).profile
    assert (p.name, p.total_timesteps, p.eval_every, p.n_eval_reaches, p.n_seeds) == (
        name, steps, every, reaches, seeds)


def test_env_kwargs_build_the_env() -> None:
    from armrepro.task import ArmReachEnv

    c = compose_config(["strength=0.5", "env.reward_mode=replace", "env.target_radius=0.05"])
    kw = env_kwargs(c)
    assert kw["config"] == c.env and kw["config"] is not c.env and kw["strength"] == 0.5
    env = ArmReachEnv(**kw)
    assert env.reward_mode == "replace" and type(env.reward_mode) is str
    assert env.target_radius == 0.05 and env.params.strength == 0.5
    assert ArmReachEnv(**env_kwargs(c, target_radius=0.02)).target_radius == 0.02 and c.env.target_radius == 0.05


# --- output dirs, sweeps, launchers -------------------------------------------------------------
def test_run_and_sweep_dirs_coincide() -> None:
    cfg = _compose_raw(["algo=ddpg", "her=\"false\"", "strength=0.5", "seed=3"], hydra_node=True)
    # the run driver, not Hydra, chooses each run's directory (backend and variant included), so Hydra
    # creates no empty ones: a single run's job directory is the working directory (a run rejected by
    # validation leaves no directory), a sweep's is the runs root (Hydra writes multirun.yaml there)
    assert cfg.hydra.run.dir == "." and cfg.hydra.sweep.dir == "outputs/runs/quick" and cfg.hydra.sweep.subdir == "."
    assert cfg.hydra.job.name == "train"
    assert isinstance(to_config(cfg), Config)  # the hydra node is dropped


def _sweep_jobs(overrides: list[str]) -> list[list[str]]:
    """The override lists of a ``-m`` sweep, in the order the sweeper hands them to the launcher."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    cfg = _compose_raw(overrides, hydra_node=True)
    params = [f"{k}={v}" for k, v in cfg.hydra.sweeper.params.items()]
    return BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(params), None)[0]


@pytest.mark.parametrize("profile, n_jobs", [("paper", 256), ("quick", 16), ("smoke", 16)])  # quick: 100 % only
def test_sweep_grid_follows_profile(profile: str, n_jobs: int) -> None:
    cfg = _compose_raw([f"profile={profile}"], hydra_node=True)
    params = dict(cfg.hydra.sweeper.params)
    n_seeds = compose_config([f"profile={profile}"]).profile.n_seeds
    assert params["seed"] == f"range(0,{n_seeds})"
    jobs = _sweep_jobs([f"profile={profile}"])
    assert len(jobs) == n_jobs
    assert {"her=\"true\"", "her=\"false\""} <= {o for job in jobs for o in job}
    for job in (jobs[0], jobs[-1]):  # every job's override list composes
        compose_config(job + [f"profile={profile}"])


@pytest.mark.parametrize("backend", ["sb3", "batched"])
def test_sweep_queue_is_longest_first(backend: str) -> None:
    """The grid's jobs reach the launcher in non-increasing estimated cost, one at a time."""
    from armrepro.runs.schedule import job_cost, training_cost

    jobs = _sweep_jobs(["profile=smoke"])  # both strengths (the quick study has one: conf/sweep/strengths/)
    costs = [job_cost(compose_config([*job, "profile=smoke", f"backend={backend}"])) for job in jobs]
    work = [c for c in costs if c > 0]
    assert len(work) == (16 if backend == "sb3" else 8)
    assert work == sorted(work, reverse=True)
    td3, ddpg = (training_cost(compose_config(["profile=quick", f"algo={a}"])) for a in ("td3", "ddpg"))
    assert 2.0 < td3 / ddpg < 2.6  # hand count: 57 984 vs 2 x 25 152 FLOP per sample per env step
    launcher = _compose_raw(["hydra/launcher=local"], hydra_node=True).hydra.launcher
    assert launcher.batch_size == "1" and launcher.n_jobs == 2  # a string in joblib's schema; the plugin casts it


def test_update_matmul_flop_hand_count() -> None:
    """TD3 (64, 64), batch 128: per sample 2.5 actor + 9 critic passes of 2 x 4992 / 2 x 5056 FLOP."""
    from armrepro.runs.schedule import update_matmul_flop

    td3 = compose_config(["algo=td3"])
    assert update_matmul_flop(td3) == 128 * (2.5 * 2 * 4992 + 9 * 2 * 5056)
    ddpg = compose_config(["algo=ddpg"])  # SB2 layout: 8 -> 64, (64 + 6) -> 64 -> 1; policy_delay 1
    assert update_matmul_flop(ddpg) == 128 * (4 * 2 * 4992 + 6 * 2 * (8 * 64 + 70 * 64 + 64))


# our submitit_local.yaml shares its name with the plugin's schema node, which Hydra matches automatically
@pytest.mark.filterwarnings(r"ignore:\s*'hydra/launcher/submitit_local' is validated against ConfigStore")
@pytest.mark.parametrize(
    "launcher, target, key, value",
    [
        ("local", "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher", "n_jobs", 2),
        ("slurm", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher",
         "cpus_per_task", 1),
        ("submitit_local", "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher",
         "cpus_per_task", 1),
    ],
)
def test_launchers_compose(launcher: str, target: str, key: str, value: int) -> None:
    cfg = _compose_raw([f"hydra/launcher={launcher}"], hydra_node=True)
    launcher_cfg = OmegaConf.to_container(cfg.hydra.launcher, resolve=False)
    assert launcher_cfg["_target_"] == target and launcher_cfg[key] == value


# --- errors at composition ----------------------------------------------------------------------
def test_typo_key_on_command_line() -> None:
    with pytest.raises(ConfigCompositionException) as err:
        compose_config(["strenght=0.5"])
    assert "strenght" in _chain(err.value)


def test_typo_key_appended_with_plus() -> None:
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['algo.tua'\]"):
        compose_config(["+algo.tua=0.1"])


def test_typo_key_in_a_yaml_file(tmp_path: Path) -> None:
    (tmp_path / "algo").mkdir()
    (tmp_path / "algo" / "typo.yaml").write_text("defaults:\n  - td3\n  - _self_\ntua: 0.01\n")
    (tmp_path / "algo" / "ok.yaml").write_text("defaults:\n  - td3\n  - _self_\ntau: 0.01\n")
    search = f"hydra.searchpath=[file://{tmp_path}]"
    assert compose_config([search, "algo=ok"]).algo.tau == 0.01
    with pytest.raises(ConfigCompositionException) as err:
        compose_config([search, "algo=typo"])
    msg = _chain(err.value)
    assert "tua" in msg and "AlgoConf" in msg


@pytest.mark.parametrize(
    "override, words",
    [
        ("strength=strong", ["strength", "Float"]),
        ("seed=1.5", ["seed", "Integer"]),
        ("algo.net_arch=64", ["net_arch"]),
        ("her.copy_info_dict=maybe", ["her.copy_info_dict", "not a valid bool"]),
    ],
)
def test_wrong_type(override: str, words: list[str]) -> None:
    with pytest.raises(ConfigCompositionException) as err:
        compose_config(override.split())
    msg = _chain(err.value)
    assert all(w in msg for w in words), msg


@pytest.mark.parametrize("group, bad, allowed", [
    ("algo", "ppo", ["ddpg", "sac", "td3"]),
    ("her", "maybe", ["false", "true"]),
    ("profile", "huge", ["paper", "quick", "smoke"]),
])
def test_unknown_group_option_lists_the_options(group: str, bad: str, allowed: list[str]) -> None:
    with pytest.raises(MissingConfigException) as err:
        compose_config([f"{group}={bad}"])
    msg = str(err.value)
    assert f"Could not find '{group}/{bad}'" in msg and all(f"\t{a}" in msg for a in allowed)


@pytest.mark.parametrize("override, allowed", [
    ("env.reward_mode=sum", "[additive, replace, entry]"),
    ("her.goal_selection_strategy=random", "[future, final, episode]"),
    ("algo.name=ppo", "[ddpg, td3, sac]"),
])
def test_bad_enum_value(override: str, allowed: str) -> None:
    with pytest.raises(ConfigCompositionException) as err:
        compose_config(override.split())
    msg = _chain(err.value)
    assert "Invalid value" in msg and allowed in msg and override.split("=")[0] in msg


@pytest.mark.parametrize("override, key", [
    ("strength=0", "strength"),
    ("strength=-0.5", "strength"),
    ("profile.eval_every=0", "profile.eval_every"),
    ("profile.total_timesteps=0", "profile.total_timesteps"),
    ("profile.total_timesteps=250", "profile.total_timesteps"),
    ("profile.eval_every=150", "profile.eval_every"),
    ("env.n_sub=0", "env.n_sub"),
    ("env.target_radius=0", "env.target_radius"),
    ("env.dwell=2.0", "env.dwell"),
    ("algo.random_exploration=1.5", "algo.random_exploration"),
    ("algo.fidelity.obs_clip=-5", "algo.fidelity.obs_clip"),
    ("her.relabel_penalty=true her.copy_info_dict=false", "her.copy_info_dict"),
    ("torch_threads=0", "torch_threads"),
])
def test_cross_field_errors_name_the_key(override: str, key: str) -> None:
    with pytest.raises(ValueError, match=f"config key '{key}'"):
        compose_config(override.split())


def test_ddpg_rejects_td3_tricks() -> None:
    with pytest.raises(ValueError, match="config key 'algo.policy_delay' must be 1 for ddpg"):
        compose_config(["algo=ddpg", "algo.policy_delay=2"])
    # relabel_penalty=false needs no stored infos
    her = compose_config(["her.copy_info_dict=false", "her.relabel_penalty=false"]).her
    assert her.relabel_penalty is False


# --- packaging and import weight ----------------------------------------------------------------
def test_every_subpackage_is_listed_in_pyproject() -> None:
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    src = ROOT / "src"
    found = {".".join(p.parent.relative_to(src).parts) for p in (src / "armrepro").rglob("__init__.py")}
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"


def test_conf_is_a_package_resource() -> None:
    conf = importlib.resources.files("armrepro.conf")
    for rel in ["config.yaml", "algo/ddpg.yaml", "her/true.yaml", "profile/smoke.yaml",
                "sweep/grid.yaml", "hydra/launcher/slurm.yaml"]:
        assert conf.joinpath(rel).is_file(), rel


@pytest.mark.parametrize("strength", [1.0, 0.5])
def test_default_arm_config_is_arm_params_defaults(strength: float) -> None:
    """The composed arm shows ArmParams' own values (never null) and rebuilds them field by field."""
    import dataclasses

    from armrepro.arm import ArmParams
    from armrepro.config import ARM_FIELDS, arm_params

    c = compose_config([f"strength={strength}"])
    built, ref = arm_params(c), ArmParams(strength=strength)
    for f in dataclasses.fields(ArmParams):
        assert getattr(built, f.name) == getattr(ref, f.name), f.name
    assert set(ARM_FIELDS) == {f.name for f in dataclasses.fields(ArmParams)} - {"strength"}
    yaml_arm = OmegaConf.to_container(_compose_raw([f"strength={strength}"]).arm)
    assert set(yaml_arm) == set(ARM_FIELDS) and None not in yaml_arm.values()
    assert yaml_arm["t_act"] == ref.t_act and yaml_arm["moment_arms"][5] == list(ref.moment_arms[5])


@pytest.mark.slow
@pytest.mark.timeout(60)  # measured 1.4 s
def test_config_module_is_light(tmp_path: Path) -> None:
    code = ("import sys, armrepro.config, armrepro.conf; "
            "heavy = [m for m in ('torch', 'stable_baselines3', 'numba') if m in sys.modules]; "
            "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path)


def test_arm_overrides_reach_the_model_and_bad_ones_fail_at_composition():
    from armrepro.config import compose_config, env_kwargs
    from armrepro.task import ArmReachEnv

    c = compose_config(["arm.t_act=0.02", "arm.height=1.6"])
    env = ArmReachEnv(**env_kwargs(c))
    assert env.params.t_act == 0.02 and env.params.upper_arm_length == pytest.approx(0.186 * 1.6)
    with pytest.raises(ValueError, match=r"config key 'arm.t_act' must be a finite number > 0 \[s\]"):
        compose_config(["arm.t_act=-1"])
    with pytest.raises(ValueError, match="config key 'arm.f_max' must be a list of 6 finite numbers"):
        compose_config(["arm.f_max=[1,2]"])
