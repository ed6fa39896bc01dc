"""Typed configuration schemas (Hydra ConfigStore) and helpers to compose and validate a run config.

The YAML under ``conf/`` (packaged as ``armrepro.conf``) is merged into these dataclasses, so a
typo'd key, a wrong type or a bad enum value fails at composition with a message naming the key.
Cross-field rules that a type cannot express are checked by :func:`to_config`.

Keep this module light: DVC and the tests import it. No torch / stable-baselines3 / numba here.
"""

from __future__ import annotations

import copy
import re
import typing
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, is_dataclass, make_dataclass, replace
from enum import StrEnum
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf, open_dict, read_write

from armrepro.algorithms import ALGORITHMS, batched_names
# armrepro.arm.params and armrepro.task.settings are light (numpy only): the kernel and the env load lazily.
from armrepro.arm.params import ArmParams
from armrepro.task.settings import EnvConf, RewardMode

CONFIG_MODULE = "armrepro.conf"
CONFIG_NAME = "config"
VERSION_BASE = "1.3"


#: The algorithms of the registry (``armrepro.algorithms``): ``algo.name`` must be one of them.
AlgoName = StrEnum("AlgoName", {name: name for name in ALGORITHMS})  # type: ignore[misc]


class Backend(StrEnum):
    """Training backend: one stable-baselines3 run per job, or all seeds of a condition batched."""

    sb3 = "sb3"
    batched = "batched"


class GoalSelection(StrEnum):
    """HER goal selection strategies supported by SB3 (``random`` was dropped)."""

    future = "future"
    final = "final"
    episode = "episode"


def _conf_type(hint: Any) -> Any:
    """The OmegaConf-compatible type of an ArmParams field: tuples become lists."""
    if typing.get_origin(hint) is tuple:
        return list[_conf_type(typing.get_args(hint)[0])]
    return hint


def _conf_default(value: Any) -> Any:
    """An ArmParams default as a config value: tuples become (nested) lists."""
    return [_conf_default(v) for v in value] if isinstance(value, tuple) else value


def _arm_conf_field(f: Any, hint: Any, default: Any) -> tuple[str, Any, Any]:
    if isinstance(default, tuple):
        return f.name, _conf_type(hint), field(default_factory=lambda d=default: _conf_default(d))
    return f.name, _conf_type(hint), field(default=default)


_ARM_HINTS = typing.get_type_hints(ArmParams)
_ARM_DEFAULTS = ArmParams()
#: Fields of ``armrepro.arm.ArmParams`` except ``strength`` (that is ``Config.strength``).
ARM_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(ArmParams) if f.name != "strength")

ArmConf = make_dataclass(
    "ArmConf",
    [_arm_conf_field(f, _ARM_HINTS[f.name], getattr(_ARM_DEFAULTS, f.name))
     for f in fields(ArmParams) if f.name in ARM_FIELDS],
)
ArmConf.__module__ = __name__
ArmConf.__doc__ = (
    "The arm model: every field of ``armrepro.arm.ArmParams`` but ``strength`` (SI units, radians), "
    "defaulting to ArmParams' own values; tuples are lists (muscle order AD, PD, BRA, TRIsh, BIC, TRIl)."
)


@dataclass
class FidelityConf:
    """Optional SB2 architecture details (rl-spec §3.3); values in ``conf/algo/*.yaml``."""

    obs_clip: Optional[float] = MISSING  # SB2 DDPG clips the network inputs to [-5, 5]; null = no clip
    tf_init: bool = MISSING  # glorot-uniform kernels, zero biases (DDPG: output layers U(+-3e-3))
    critic_action_after_first_layer: bool = MISSING  # SB2 DDPG critic: action enters after fc0


@dataclass
class AlgoConf:
    """DDPG / TD3 hyperparameters; every value is set in ``conf/algo/*.yaml`` (SB2 2.10.0, rl-spec §4)."""

    name: AlgoName = MISSING
    random_exploration: float = MISSING  # SB2 hack: P(uniform random action) per training step
    gamma: float = MISSING
    learning_rate: float = MISSING  # SB3 ``learning_rate`` (used for any net without its own lr)
    actor_lr: Optional[float] = MISSING  # SB2 DDPG actor_lr; null = learning_rate
    critic_lr: Optional[float] = MISSING  # SB2 DDPG critic_lr; null = learning_rate
    buffer_size: int = MISSING  # real transitions without HER (HER runs: ``her.buffer_size``)
    batch_size: int = MISSING
    tau: float = MISSING
    train_freq: int = MISSING  # env steps between training phases (across episode ends)
    gradient_steps: int = MISSING  # gradient steps per training phase
    learning_starts: int = MISSING  # uniform-random warm-up steps (SB3 trains once num_timesteps > this)
    policy_delay: int = MISSING  # critic updates per actor/target update (DDPG: 1)
    target_policy_noise: float = MISSING  # TD3 target smoothing noise std (DDPG: 0)
    target_noise_clip: float = MISSING  # TD3 target smoothing noise clip (DDPG: 0)
    net_arch: list[int] = MISSING  # hidden layer sizes
    n_critics: int = MISSING
    fidelity: FidelityConf = MISSING


@dataclass
class HerConf:
    """Hindsight experience replay options; every value is set in ``conf/her/*.yaml`` (rl-spec §3.2, §4)."""

    enabled: bool = MISSING
    sb2_compat: bool = MISSING  # virtual dones = 0 and ``future`` never uses s_T (SB2 HER)
    n_sampled_goal: int = MISSING  # SB3: 4/(4+1) = 80 % of every batch is relabelled
    goal_selection_strategy: GoalSelection = MISSING
    copy_info_dict: bool = MISSING  # store infos so relabelled rewards keep their activation penalty
    relabel_penalty: bool = MISSING  # false: relabelled rewards without the penalty (SB2 2.10.0, info=None)
    handle_timeout_termination: bool = MISSING  # SB2: every episode end is terminal
    buffer_size: Optional[int] = MISSING  # real-transition capacity; null = ``algo.buffer_size``


@dataclass
class ProfileConf:
    """Training / evaluation budget of one run, plus the number of seeds per condition in a sweep."""

    name: str = MISSING
    total_timesteps: int = MISSING
    eval_every: int = MISSING  # env steps between evaluations; plus a final evaluation at the end
    n_eval_reaches: int = MISSING
    n_seeds: int = MISSING


@dataclass
class Config:
    """One training run (one Hydra job)."""

    algo: AlgoConf = MISSING
    her: HerConf = MISSING
    profile: ProfileConf = MISSING
    env: EnvConf = field(default_factory=EnvConf)
    arm: ArmConf = field(default_factory=ArmConf)
    strength: float = 1.0  # muscle strength factor (paper: 1.0 and 0.5)
    seed: int = 0
    backend: Backend = Backend.sb3  # batched: the seed=0 job trains all profile.n_seeds seeds of its condition
    keep_stale: bool = False  # true: a finished run trained by other code is kept (and labelled stale), not retrained
    torch_threads: int = 1  # torch.set_num_threads per run (determinism, speed: rl-spec §5.3)
    progress_bar: Optional[bool] = None  # None = only when stderr is a TTY
    out_root: str = "outputs/runs"  # conf/config.yaml sets outputs/runs/<profile>


#: Config keys that do not change a run's results (left out of its hash and of its variant).
NON_RESULT_KEYS: tuple[str, ...] = ("progress_bar", "out_root", "keep_stale")

cs = ConfigStore.instance()
cs.store(name="base_config", node=Config)


# --- validation -------------------------------------------------------------------------------
def _require(ok: bool, key: str, msg: str, value: Any) -> None:
    if not ok:
        raise ValueError(f"config key '{key}' {msg}, got {value!r}")


def validate(c: Config) -> Config:
    """Check the cross-field rules that types cannot express; raise ValueError naming the key."""
    _require(c.strength > 0, "strength", "must be > 0", c.strength)
    _require(c.seed >= 0, "seed", "must be >= 0", c.seed)
    _require(c.torch_threads >= 1, "torch_threads", "must be >= 1", c.torch_threads)

    e = c.env
    _require(e.target_radius > 0, "env.target_radius", "must be > 0 [m]", e.target_radius)
    _require(e.timeout > 0, "env.timeout", "must be > 0 [s]", e.timeout)
    _require(0 <= e.dwell <= e.timeout, "env.dwell", f"must be in [0, env.timeout={e.timeout}] [s]", e.dwell)
    _require(e.n_sub >= 1, "env.n_sub", "must be >= 1", e.n_sub)
    _require(e.activation_weight >= 0, "env.activation_weight", "must be >= 0", e.activation_weight)

    p = c.profile
    _require(p.total_timesteps > 0, "profile.total_timesteps", "must be > 0", p.total_timesteps)
    _require(p.eval_every > 0, "profile.eval_every", "must be > 0", p.eval_every)
    _require(p.n_eval_reaches >= 1, "profile.n_eval_reaches", "must be >= 1", p.n_eval_reaches)
    _require(p.n_seeds >= 1, "profile.n_seeds", "must be >= 1", p.n_seeds)

    a = c.algo
    _require(0.0 <= a.random_exploration <= 1.0, "algo.random_exploration", "must be in [0, 1]",
             a.random_exploration)
    _require(0.0 < a.gamma <= 1.0, "algo.gamma", "must be in (0, 1]", a.gamma)
    _require(a.learning_rate > 0, "algo.learning_rate", "must be > 0", a.learning_rate)
    for key in ("actor_lr", "critic_lr"):
        v = getattr(a, key)
        _require(v is None or v > 0, f"algo.{key}", "must be > 0 or null", v)
    _require(a.buffer_size >= 1, "algo.buffer_size", "must be >= 1", a.buffer_size)
    _require(a.batch_size >= 1, "algo.batch_size", "must be >= 1", a.batch_size)
    _require(0.0 < a.tau <= 1.0, "algo.tau", "must be in (0, 1]", a.tau)
    _require(a.train_freq >= 1, "algo.train_freq", "must be >= 1", a.train_freq)
    _require(a.gradient_steps >= 1 or a.gradient_steps == -1, "algo.gradient_steps",
             "must be >= 1 (or -1 = as many as env steps)", a.gradient_steps)
    _require(a.learning_starts >= 0, "algo.learning_starts", "must be >= 0", a.learning_starts)
    _require(a.policy_delay >= 1, "algo.policy_delay", "must be >= 1", a.policy_delay)
    _require(a.target_policy_noise >= 0, "algo.target_policy_noise", "must be >= 0", a.target_policy_noise)
    _require(a.target_noise_clip >= 0, "algo.target_noise_clip", "must be >= 0", a.target_noise_clip)
    _require(len(a.net_arch) >= 1 and all(n >= 1 for n in a.net_arch), "algo.net_arch",
             "must be a non-empty list of positive layer sizes", a.net_arch)
    _require(a.n_critics >= 1, "algo.n_critics", "must be >= 1", a.n_critics)
    # SB3 collects whole train_freq chunks: learn(250) with train_freq 100 runs 300 steps.
    _require(p.total_timesteps % a.train_freq == 0, "profile.total_timesteps",
             f"must be a multiple of algo.train_freq={a.train_freq} (SB3 never stops inside a rollout)",
             p.total_timesteps)
    _require(p.eval_every % a.train_freq == 0, "profile.eval_every",
             f"must be a multiple of algo.train_freq={a.train_freq} (runs learn in eval_every chunks)",
             p.eval_every)
    fo = a.fidelity.obs_clip
    _require(fo is None or fo > 0, "algo.fidelity.obs_clip", "must be > 0 or null", fo)
    if c.backend == Backend.batched:
        _require(ALGORITHMS[str(a.name)].batched, "algo.name",
                 f"is not implemented by backend=batched (it implements {batched_names()}; use backend=sb3)",
                 str(a.name))
    if a.name == AlgoName.ddpg:
        # SB3's DDPG hard-codes these (ddpg/ddpg.py): it is TD3 without the three tricks.
        _require(a.policy_delay == 1, "algo.policy_delay", "must be 1 for ddpg", a.policy_delay)
        _require(a.target_noise_clip == 0 or a.target_policy_noise == 0, "algo.target_noise_clip",
                 "must be 0 for ddpg (no target policy smoothing)", a.target_noise_clip)

    arm_params(c)  # builds ArmParams: a bad arm override fails here, naming the field

    h = c.her
    _require(h.buffer_size is None or h.buffer_size >= 1, "her.buffer_size", "must be >= 1 or null",
             h.buffer_size)
    if h.enabled:
        _require(h.n_sampled_goal >= 1, "her.n_sampled_goal", "must be >= 1", h.n_sampled_goal)
        _require(not h.relabel_penalty or h.copy_info_dict, "her.copy_info_dict",
                 "must be true when her.relabel_penalty is true (the activation penalty travels in info)",
                 h.copy_info_dict)
    return c


def _check_no_extra_keys(obj: Any, prefix: str = "") -> None:
    """Reject keys that are not schema fields (``+key=value`` bypasses the struct check)."""
    names = {f.name for f in fields(obj)}
    extra = sorted(set(vars(obj)) - names)
    if extra:
        raise ValueError(f"unknown config key(s) {[prefix + k for k in extra]}; allowed: {sorted(names)}")
    for name in names:
        value = getattr(obj, name)
        if is_dataclass(value):
            _check_no_extra_keys(value, f"{prefix}{name}.")


def to_config(cfg: DictConfig) -> Config:
    """Convert a composed DictConfig (without the ``hydra`` node) to a validated :class:`Config`."""
    if "hydra" in cfg:
        cfg = copy.deepcopy(cfg)
        with open_dict(cfg), read_write(cfg):
            del cfg["hydra"]
    obj = OmegaConf.to_object(cfg)
    if not isinstance(obj, Config):
        raise TypeError(f"expected a config composed on the 'base_config' schema, got {type(obj).__name__}")
    _check_no_extra_keys(obj)
    return validate(obj)


_BOOL_CHOICE = re.compile(r"^(?P<key>her)=(?P<val>(?:true|false)(?:,(?:true|false))*)$", re.IGNORECASE)


def normalize_overrides(overrides: Sequence[str]) -> list[str]:
    """Quote bare ``true``/``false`` choices of the ``her`` group (``her=true,false`` becomes quoted).

    Hydra's override grammar parses a bare ``true`` as a bool, and a config-group choice must be a
    string (``ValueError: Config group override must be a string or a list. Got bool``). The
    entry point applies this to ``sys.argv`` so ``her=true`` / ``-m her=true,false`` work as typed.
    Everything else is passed through unchanged.
    """
    out = []
    for ov in overrides:
        m = _BOOL_CHOICE.match(ov)
        if m:
            ov = m["key"] + "=" + ",".join(f'"{v.lower()}"' for v in m["val"].split(","))
        out.append(ov)
    return out


def compose_config(overrides: list[str] | None = None, config_name: str = CONFIG_NAME) -> Config:
    """Compose ``armrepro.conf`` with Hydra's Compose API (no output dirs) and validate it."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    ovs = normalize_overrides(overrides or [])
    if GlobalHydra.instance().is_initialized():  # e.g. inside a running Hydra app
        return to_config(compose(config_name, overrides=ovs))
    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        return to_config(compose(config_name, overrides=ovs))


def arm_params(c: Config) -> ArmParams:
    """The run's ``ArmParams``: ``c.arm`` at ``c.strength``; a bad value fails naming the field."""
    try:
        return ArmParams(strength=float(c.strength), **asdict(c.arm))
    except (TypeError, ValueError) as err:
        raise ValueError(f"config group 'arm': {err}") from err


def env_kwargs(c: Config, **env: Any) -> dict[str, Any]:
    """Keyword arguments for ``ArmReachEnv`` (config, strength, params); ``env`` replaces env fields."""
    return {"config": replace(c.env, **env), "strength": float(c.strength), "params": arm_params(c)}


__all__ = [
    "NON_RESULT_KEYS",
    "AlgoConf", "AlgoName", "ArmConf", "Backend", "Config", "EnvConf", "FidelityConf", "GoalSelection", "HerConf",
    "ProfileConf", "RewardMode", "arm_params", "compose_config", "env_kwargs", "normalize_overrides", "to_config",
    "validate",
]
