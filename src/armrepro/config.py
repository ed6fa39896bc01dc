"""Typed configuration schemas (Hydra ConfigStore) and helpers to compose and validate a run config.

The YAML under ``conf/`` (packaged as ``armrepro.conf``) is merged into these dataclasses, so a
typo'd key, a wrong type or a bad enum value fails at composition with a message naming the key.
Cross-field rules that a type cannot express are checked by :func:`to_config`.

Keep this module light: DVC and the tests import it. No torch / stable-baselines3 / numba here.
"""

from __future__ import annotations

import copy
import math
import re
import typing
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, is_dataclass, make_dataclass, replace
from enum import StrEnum
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from hydra.errors import CompactHydraException
from omegaconf import MISSING, DictConfig, OmegaConf, open_dict, read_write

from armrepro.algorithms import ALGORITHMS, batched_names
# armrepro.arm.params and armrepro.task.settings are light (numpy only): the kernel and the env load lazily.
from armrepro.arm.params import DEFAULT_STRENGTH, JOINT_STOPS, MUSCLE_CODES, N_MUSCLES, ArmParams, check_solimp
from armrepro.paths import RUNS_ROOT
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


#: One line per backend for ``python -m armrepro --help`` (tests check every backend has one).
BACKEND_HELP: dict[Backend, str] = {
    Backend.sb3: "one stable-baselines3 model per job (the reference implementation)",
    Backend.batched: "the seed=0 job trains all profile.n_seeds seeds of its condition together (faster)",
}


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
    """Optional SB2 architecture details (docs/algorithms.md, "DDPG and TD3 settings"); values in ``conf/algo/*.yaml``."""

    obs_clip: Optional[float] = MISSING  # SB2 DDPG clips the network inputs to [-5, 5]; null = no clip
    tf_init: bool = MISSING  # glorot-uniform kernels, zero biases (DDPG: output layers U(+-3e-3))
    critic_action_after_first_layer: bool = MISSING  # SB2 DDPG critic: action enters after fc0


@dataclass
class AlgoConf:
    """An algorithm's hyperparameters, set in ``conf/algo/<name>.yaml`` (DDPG / TD3: SB2 2.10.0; docs/algorithms.md).

    The fields without a default every algorithm has and every YAML sets. The optional ones only some
    algorithms take: the registry row names those it requires (``armrepro.algorithms.Algorithm.sb3_kwargs``),
    and an algorithm's keyword arguments that no field holds are ``kwargs`` (``Algorithm.own_kwargs``).
    """

    name: AlgoName = MISSING
    random_exploration: float = MISSING  # SB2 hack: P(uniform random action) per training step
    action_noise_std: float = MISSING  # Gaussian noise N(0, std) on the policy's [-1, 1] action in training (0 = none)
    gamma: float = MISSING
    learning_rate: float = MISSING  # SB3 ``learning_rate`` (used for any net without its own lr)
    actor_lr: Optional[float] = None  # SB2 DDPG actor_lr; null = learning_rate
    critic_lr: Optional[float] = None  # SB2 DDPG critic_lr; null = learning_rate
    buffer_size: int = MISSING  # real transitions without HER (HER runs: ``her.buffer_size``)
    batch_size: int = MISSING
    tau: float = MISSING
    train_freq: int = MISSING  # env steps between training phases (across episode ends)
    gradient_steps: int = MISSING  # gradient steps per training phase
    learning_starts: int = MISSING  # uniform-random warm-up steps (SB3 trains once num_timesteps > this)
    policy_delay: Optional[int] = None  # TD3: critic updates per actor/target update (DDPG: 1); null = none such
    target_policy_noise: Optional[float] = None  # TD3 target smoothing noise std (DDPG: 0)
    target_noise_clip: Optional[float] = None  # TD3 target smoothing noise clip (DDPG: 0)
    net_arch: list[int] = MISSING  # hidden layer sizes
    n_critics: int = MISSING
    fidelity: FidelityConf = MISSING
    #: the algorithm's own SB3 keyword arguments (exactly the registry row's ``own_kwargs``, e.g. SAC's
    #: ``ent_coef``); empty for DDPG and TD3, and then no part of a run's hash (``runs.identity.result_dict``)
    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class HerConf:
    """Hindsight experience replay options; every value is set in ``conf/her/*.yaml`` (docs/algorithms.md, "HER")."""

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


class EvalStart(StrEnum):
    """Where the first reach of an evaluation starts (docs/fidelity.md: the reading ``eval-from-training``)."""

    seeded = "seeded"  # a rest posture drawn with the evaluation's seed (the default)
    training = "training"  # the training arm's state at that moment (reading eval-from-training)


@dataclass
class EvalConf:
    """How a run's evaluations (every ``profile.eval_every`` steps, and the final one) are rolled out."""

    start: EvalStart = EvalStart.seeded


@dataclass
class Config:
    """One training run (one Hydra job)."""

    algo: AlgoConf = MISSING
    her: HerConf = MISSING
    profile: ProfileConf = MISSING
    env: EnvConf = field(default_factory=EnvConf)
    arm: ArmConf = field(default_factory=ArmConf)
    evaluation: EvalConf = field(default_factory=EvalConf)
    strength: float = DEFAULT_STRENGTH  # muscle strength factor (the study's: conf/sweep/grid.yaml)
    seed: int = 0
    backend: Backend = Backend.sb3  # batched: the seed=0 job trains all profile.n_seeds seeds of its condition
    keep_stale: bool = False  # true: a finished run trained by other code is kept (and labelled stale), not retrained
    torch_threads: int = 1  # torch.set_num_threads per run (determinism and speed: docs/algorithms.md)
    progress_bar: Optional[bool] = None  # None = only when stderr is a TTY
    #: one root per profile, ``outputs/runs/<profile>`` (armrepro.paths); the driver adds <backend>[/<variant>]
    out_root: str = f"{RUNS_ROOT}/${{profile.name}}"
    #: the readings applied (conf/reading/<name>.yaml each sets readings.<name>: true): names only; the
    #: settings they change are in the config itself (and name the run's variant, runs.identity)
    readings: dict[str, bool] = field(default_factory=dict)


#: Config keys that do not change a run's results (left out of its hash and of its variant).
NON_RESULT_KEYS: tuple[str, ...] = ("progress_bar", "out_root", "keep_stale", "readings")
#: HER settings that cannot change a run without HER (no relabelling): left out of its hash and variant.
HER_ONLY_KEYS: tuple[str, ...] = ("sb2_compat", "n_sampled_goal", "goal_selection_strategy", "copy_info_dict",
                                  "relabel_penalty")

cs = ConfigStore.instance()
cs.store(name="base_config", node=Config)


# --- `python -m armrepro --help` (conf/hydra/help/armrepro.yaml) -------------------------------
def backends_help() -> str:
    """One line per training backend, ``name  what it does`` (for the --help text)."""
    width = max(len(b.value) for b in Backend)
    return "\n".join(f"{b.value:<{width}}  {BACKEND_HELP[b]}" for b in Backend)


def launcher_choices() -> str:
    """The launchers of ``conf/hydra/launcher/`` (the ``hydra/launcher`` choices armrepro ships)."""
    import importlib.resources

    folder = importlib.resources.files(CONFIG_MODULE).joinpath("hydra", "launcher")
    names = sorted(f.name.removesuffix(".yaml") for f in folder.iterdir() if f.name.endswith(".yaml"))
    return ", ".join(f"{n} (default)" if n == DEFAULT_LAUNCHER else n for n in names)


#: The launcher of ``-m`` (conf/config.yaml's ``override hydra/launcher``).
DEFAULT_LAUNCHER = "local"

OmegaConf.register_new_resolver("armrepro.backends", backends_help, replace=True)
OmegaConf.register_new_resolver("armrepro.launchers", launcher_choices, replace=True)


# --- validation -------------------------------------------------------------------------------
class ConfigError(CompactHydraException, ValueError):
    """A config value outside its allowed range; the message names the key (Hydra prints no traceback)."""


#: Largest float32: rewards are stored as float32 in the replay buffers, so a larger one becomes inf.
FLOAT32_MAX = 3.4028234663852886e38
#: numpy's legacy seeding (``np.random.seed``, called by SB3's ``set_random_seed``) takes 0 .. 2**32 - 1.
SEED_MAX = 2**32 - 1
#: Joint stops and the optimal posture lie within half a turn either way [rad]: a joint of the planar
#: arm never turns a full circle, and the kinematics repeat every 2 pi.
JOINT_ANGLE_LIMIT = math.pi
#: |n dt - duration| tolerance of a duration that must be a whole number of control steps (as the env's).
_STEP_TOL = 1e-6
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


def _require(ok: bool, key: str, msg: str, value: Any) -> None:
    """Raise :class:`ConfigError` ``config key '<key>' <msg>, got <value>`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"config key '{key}' {msg}, got {value!r}")


def _g(x: float) -> str:
    """A bound in messages: an integer as such, else 4 significant digits."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:.4g}"


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    """``> 0``, ``<= 1``, ``in (0, 1]``, ... for the bounds given (None = unbounded)."""
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{_g(lo)}, {_g(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {_g(lo)}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {_g(hi)}"
    return ""


def _in_range(v: float, lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> bool:
    return ((lo is None or (v > lo if lo_open else v >= lo))
            and (hi is None or (v < hi if hi_open else v <= hi)))


def _is_real(v: Any) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _number(key: str, value: Any, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
            hi_open: bool = False, unit: str = "", integer: bool = False, null: bool = False,
            why: str = "") -> None:
    """Require a finite number (an integer if ``integer``; None too if ``null``) within the bounds."""
    if null and value is None:
        return
    kind = "an integer" if integer else "a finite number"
    parts = (kind, _range_text(lo, hi, lo_open, hi_open), f"[{unit}]" if unit else "")
    text = " ".join(t for t in parts if t)
    text += " or null" if null else ""
    text += f" ({why})" if why else ""
    ok = (isinstance(value, int) and not isinstance(value, bool)) if integer else _is_real(value)
    _require(ok and _in_range(value, lo, hi, lo_open, hi_open), key, f"must be {text}", value)


def _numbers(key: str, value: Any, n: int, what: str, lo: float | None = None, hi: float | None = None, *,
             lo_open: bool = False, unit: str = "") -> list[float]:
    """Require a list of ``n`` finite numbers (one per ``what``) within the bounds; the list as floats."""
    parts = (f"must be a list of {n} finite numbers", _range_text(lo, hi, lo_open, False),
             f"[{unit}]" if unit else "")
    text = " ".join(t for t in parts if t) + f", one per {what}"
    ok = isinstance(value, (list, tuple)) and len(value) == n and all(
        _is_real(v) and _in_range(v, lo, hi, lo_open, False) for v in value)
    _require(ok, key, text, value)
    return [float(v) for v in value]


def _whole_steps(duration: float, dt: float) -> bool:
    """Is ``duration`` a whole number of control steps ``dt`` (the env's rule)?"""
    n = duration / dt
    return abs(n - round(n)) <= _STEP_TOL


def _validate_top(c: Config) -> None:
    _number("strength", c.strength, 0, lo_open=True, why="the factor of every maximum muscle force")
    _number("seed", c.seed, 0, SEED_MAX, integer=True, why="numpy's seeding range")
    _number("torch_threads", c.torch_threads, 1, integer=True)
    _require(isinstance(c.out_root, str) and c.out_root.strip() != "", "out_root",
             "must be a non-empty directory path", c.out_root)


def _validate_arm(c: Config) -> ArmParams:
    """The arm's fields (SI units, radians), then the ArmParams they build."""
    arm = c.arm
    for name, unit in (("body_mass", "kg"), ("height", "m"), ("endpoint_from_elbow", "m"), ("t_act", "s"),
                       ("t_deact", "s"), ("dt", "s"), ("fl_width", ""), ("fv_a_hill", ""),
                       ("vmax_per_lopt", "1/s"), ("pee_slack", ""), ("pee_stiffness", "")):
        _number(f"arm.{name}", getattr(arm, name), 0, lo_open=True, unit=unit)
    _number("arm.fv_g_max", arm.fv_g_max, 1, lo_open=True, why="eccentric force above the isometric one")
    _number("arm.pee_cap", arm.pee_cap, 0, unit="F_max")
    _number("arm.joint_damping", arm.joint_damping, 0, unit="N m s/rad")
    _require(arm.joint_stops in JOINT_STOPS, "arm.joint_stops", "must be one of " + ", ".join(JOINT_STOPS)
             + " (rigid constraint, MotorNet's clamp, MuJoCo's soft limits)", arm.joint_stops)
    _number("arm.limit_timeconst", arm.limit_timeconst, 0, lo_open=True, unit="s", why="the soft limits' time constant")
    _number("arm.limit_dampratio", arm.limit_dampratio, 0, lo_open=True)
    solimp = _numbers("arm.limit_solimp", arm.limit_solimp, 5, "value of (d_min, d_max, width [rad], midpoint, power)")
    try:
        check_solimp(tuple(solimp))
    except ValueError as err:
        _require(False, "arm.limit_solimp", "must be " + str(err).removeprefix("limit_solimp needs ").rsplit(
            "; got", 1)[0] + " (d_min, d_max, width [rad], midpoint, power)", arm.limit_solimp)
    muscles = f"muscle ({', '.join(MUSCLE_CODES)})"
    _numbers("arm.f_max", arm.f_max, N_MUSCLES, muscles, 0, lo_open=True, unit="N")
    _numbers("arm.l_opt", arm.l_opt, N_MUSCLES, muscles, 0, lo_open=True, unit="m")
    lim = JOINT_ANGLE_LIMIT
    joints = "joint (shoulder, elbow)"
    q_min = _numbers("arm.q_min", arm.q_min, 2, joints, -lim, lim, unit="rad")
    q_max = _numbers("arm.q_max", arm.q_max, 2, joints, -lim, lim, unit="rad")
    for j, name in enumerate(("shoulder", "elbow")):
        _require(q_min[j] < q_max[j], "arm.q_min", f"must be below arm.q_max={q_max} for every joint "
                 f"({name}: {q_min[j]:g} >= {q_max[j]:g} rad)", q_min)
    _numbers("arm.q_opt", arm.q_opt, 2, joints, -lim, lim, unit="rad")
    rows = arm.moment_arms
    _require(isinstance(rows, (list, tuple)) and len(rows) == N_MUSCLES and all(
        isinstance(r, (list, tuple)) and len(r) == 2 and all(_is_real(v) for v in r) for r in rows),
        "arm.moment_arms",
        f"must be {N_MUSCLES} rows [shoulder, elbow] of finite numbers [m], one per {muscles}", rows)
    p = arm_params(c)
    # a moment arm is the distance of a muscle's line of action from the joint: never beyond the arm
    reach = p.upper_arm_length + p.endpoint_from_elbow
    _require(all(abs(v) <= reach for r in rows for v in r), "arm.moment_arms",
             f"must be in [-{_g(reach)}, {_g(reach)}] [m] (no longer than the arm's reach, upper arm + "
             f"arm.endpoint_from_elbow)", rows)
    return p


def _validate_env(c: Config, p: ArmParams) -> None:
    """The task settings, against the arm (joint limits, reach, control period) and the budget."""
    e, dt = c.env, p.dt
    reach = p.upper_arm_length + p.endpoint_from_elbow
    _number("env.target_radius", e.target_radius, 0, reach, lo_open=True, hi_open=True, unit="m",
            why=f"below the arm's reach {_g(reach)} m = upper arm {_g(p.upper_arm_length)} m + "
                f"arm.endpoint_from_elbow {_g(p.endpoint_from_elbow)} m: a larger target holds every posture")
    budget = c.profile.total_timesteps * dt if _is_real(c.profile.total_timesteps) else math.inf
    _number("env.timeout", e.timeout, dt, budget, unit="s",
            why=f"from one control step arm.dt={_g(dt)} s to the whole run, profile.total_timesteps x arm.dt")
    _require(_whole_steps(e.timeout, dt), "env.timeout", f"must be a whole multiple of arm.dt={_g(dt)} [s]",
             e.timeout)
    _number("env.dwell", e.dwell, 0, e.timeout, unit="s", why="at most env.timeout")
    _require(_whole_steps(e.dwell, dt), "env.dwell", f"must be a whole multiple of arm.dt={_g(dt)} [s]",
             e.dwell)
    _number("env.n_sub", e.n_sub, 1, integer=True, why="Euler sub-steps per control step")
    for key in ("step_reward", "target_reward"):
        _number(f"env.{key}", getattr(e, key), -FLOAT32_MAX, FLOAT32_MAX, why="float32 replay buffers")
    _number("env.activation_weight", e.activation_weight, 0, FLOAT32_MAX, why="float32 replay buffers")
    # targets and start postures are drawn in [goal_low, goal_high] for both joints
    lo, hi = max(p.q_min), min(p.q_max)
    limits = f"[max(arm.q_min), min(arm.q_max)] = [{_g(lo)}, {_g(hi)}] rad, arm.q_min={list(p.q_min)}, " \
             f"arm.q_max={list(p.q_max)}"
    _number("env.goal_low", e.goal_low, lo, unit="rad",
            why=f"the goal range lies within the joint limits {limits}")
    _number("env.goal_high", e.goal_high, None, hi, unit="rad",
            why=f"the goal range lies within the joint limits {limits}")
    _require(e.goal_low < e.goal_high, "env.goal_high", f"must be > env.goal_low={_g(e.goal_low)} [rad]",
             e.goal_high)


def _validate_profile(c: Config) -> None:
    p = c.profile
    _require(isinstance(p.name, str) and bool(_NAME.match(p.name)) and p.name not in (".", ".."),
             "profile.name", "must be a name of letters, digits, '_', '-' and '.' (it names the runs "
             "directory)", p.name)
    _number("profile.total_timesteps", p.total_timesteps, 1, integer=True, unit="env steps")
    _number("profile.eval_every", p.eval_every, 1, integer=True, unit="env steps")
    _number("profile.n_eval_reaches", p.n_eval_reaches, 1, integer=True)
    _number("profile.n_seeds", p.n_seeds, 1, SEED_MAX + 1, integer=True)
    if c.backend == Backend.batched:
        # the seed=0 job trains seeds 0 .. n_seeds-1 together: a larger seed would never be trained
        _require(c.seed < p.n_seeds, "seed",
                 f"must be < profile.n_seeds={p.n_seeds} with backend=batched (the seed=0 job trains seeds "
                 f"0..{p.n_seeds - 1} of its condition together; raise profile.n_seeds or use backend=sb3)",
                 c.seed)


def _validate_algo(c: Config) -> None:
    a, p = c.algo, c.profile
    _number("algo.random_exploration", a.random_exploration, 0, 1, why="a probability per step")
    _number("algo.action_noise_std", a.action_noise_std, 0, 10, why="std of N(0, std) on the [-1, 1] action")
    _number("algo.gamma", a.gamma, 0, 1, lo_open=True)
    _number("algo.learning_rate", a.learning_rate, 0, lo_open=True)
    for key in ("actor_lr", "critic_lr"):
        _number(f"algo.{key}", getattr(a, key), 0, lo_open=True, null=True, why="null = algo.learning_rate")
    _number("algo.buffer_size", a.buffer_size, 1, integer=True, unit="transitions")
    _number("algo.batch_size", a.batch_size, 1, integer=True)
    _number("algo.tau", a.tau, 0, 1, lo_open=True)
    _number("algo.train_freq", a.train_freq, 1, integer=True, unit="env steps")
    _require(isinstance(a.gradient_steps, int) and (a.gradient_steps >= 1 or a.gradient_steps == -1),
             "algo.gradient_steps", "must be an integer >= 1 (or -1 = as many as env steps)",
             a.gradient_steps)
    _number("algo.learning_starts", a.learning_starts, 0, integer=True, unit="env steps")
    _number("algo.policy_delay", a.policy_delay, 1, integer=True, null=True)
    _number("algo.target_policy_noise", a.target_policy_noise, 0, null=True, why="std of the normalised action noise")
    _number("algo.target_noise_clip", a.target_noise_clip, 0, null=True)
    _require(isinstance(a.net_arch, (list, tuple)) and len(a.net_arch) >= 1
             and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in a.net_arch),
             "algo.net_arch", "must be a non-empty list of positive layer sizes", a.net_arch)
    _number("algo.n_critics", a.n_critics, 1, integer=True)
    # SB3 collects whole train_freq chunks: learn(250) with train_freq 100 runs 300 steps.
    _require(p.total_timesteps % a.train_freq == 0, "profile.total_timesteps",
             f"must be a multiple of algo.train_freq={a.train_freq} (SB3 never stops inside a rollout)",
             p.total_timesteps)
    _require(p.eval_every % a.train_freq == 0, "profile.eval_every",
             f"must be a multiple of algo.train_freq={a.train_freq} (runs learn in eval_every chunks)",
             p.eval_every)
    _number("algo.fidelity.obs_clip", a.fidelity.obs_clip, 0, lo_open=True, null=True, why="null = no clip")
    row = ALGORITHMS[str(a.name)]
    if c.backend == Backend.batched:
        _require(row.batched, "algo.name",
                 f"is not implemented by backend=batched (it implements {batched_names()}; use backend=sb3)",
                 str(a.name))
    _validate_algo_kwargs(a, row)
    if a.name == AlgoName.ddpg:
        # SB3's DDPG hard-codes these (ddpg/ddpg.py): it is TD3 without the three tricks.
        _require(a.policy_delay in (None, 1), "algo.policy_delay", "must be 1 for ddpg", a.policy_delay)
        _require(not a.target_noise_clip or not a.target_policy_noise, "algo.target_noise_clip",
                 "must be 0 for ddpg (no target policy smoothing)", a.target_noise_clip)
        _require(a.n_critics == 1, "algo.n_critics",
                 "must be 1 for ddpg (two critics are TD3's clipped double Q)", a.n_critics)


def _validate_algo_kwargs(a: AlgoConf, row: Any) -> None:
    """The optional fields the registry row requires are set; ``algo.kwargs`` holds exactly its own kwargs."""
    for name in row.sb3_kwargs:
        _require(getattr(a, name) is not None, f"algo.{name}",
                 f"must be set for {row.name} (a keyword argument of its SB3 class, armrepro.algorithms)", None)
    own, given = set(row.own_kwargs), set(a.kwargs)
    takes = f"{row.name} takes {sorted(own)}" if own else f"{row.name} takes none"
    for key in sorted(given - own):
        _require(False, f"algo.kwargs.{key}", f"is not a keyword argument of {row.name} ({takes}; armrepro.algorithms)",
                 a.kwargs[key])
    for key in sorted(own - given):
        _require(False, f"algo.kwargs.{key}", f"must be set for {row.name} (conf/algo/{row.name}.yaml)", None)
    for key, value in sorted(a.kwargs.items()):
        _require(value is None or isinstance(value, (str, int, float, bool)), f"algo.kwargs.{key}",
                 "must be a number, a string, true, false or null", value)


def _validate_her(c: Config, p: ArmParams) -> None:
    h, a = c.her, c.algo
    _number("her.buffer_size", h.buffer_size, 1, integer=True, null=True, unit="transitions",
            why="null = algo.buffer_size")
    if h.enabled:
        _number("her.n_sampled_goal", h.n_sampled_goal, 1, integer=True)
        _require(not h.relabel_penalty or h.copy_info_dict, "her.copy_info_dict",
                 "must be true when her.relabel_penalty is true (the activation penalty travels in info)",
                 h.copy_info_dict)
        # HER samples only finished reaches; SB3 (and the batched backend) train after a rollout
        # once num_timesteps > learning_starts
        n_steps = round(c.env.timeout / p.dt)
        first_train = a.train_freq * (a.learning_starts // a.train_freq + 1)
        _require(n_steps <= first_train, "env.timeout",
                 f"must be <= {_g(first_train * p.dt)} s with HER: a reach must end before the first "
                 f"training phase at step {first_train} (algo.train_freq={a.train_freq}, "
                 f"algo.learning_starts={a.learning_starts}; here {n_steps} steps of arm.dt={_g(p.dt)} s)",
                 c.env.timeout)


def validate(c: Config) -> Config:
    """Check every value (finite, in its physical range) and the cross-field rules; ConfigError names the key.

    Nothing is written before this passes: the entry point calls it (through :func:`to_config`)
    before the run driver creates any file.
    """
    _validate_top(c)
    _validate_profile(c)
    _validate_algo(c)
    p = _validate_arm(c)
    _validate_env(c, p)
    _validate_her(c, p)
    return c


def _check_no_extra_keys(obj: Any, prefix: str = "") -> None:
    """Reject keys that are not schema fields (``+key=value`` bypasses the struct check)."""
    names = {f.name for f in fields(obj)}
    extra = sorted(set(vars(obj)) - names)
    if extra:
        raise ConfigError(f"unknown config key(s) {[prefix + k for k in extra]}; allowed: {sorted(names)}")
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
        raise ConfigError(f"config group 'arm': {err}") from err


def env_kwargs(c: Config, **env: Any) -> dict[str, Any]:
    """Keyword arguments for ``ArmReachEnv`` (config, strength, params); ``env`` replaces env fields."""
    return {"config": replace(c.env, **env), "strength": float(c.strength), "params": arm_params(c)}


__all__ = [
    "BACKEND_HELP", "DEFAULT_LAUNCHER", "HER_ONLY_KEYS", "NON_RESULT_KEYS",
    "AlgoConf", "AlgoName", "ArmConf", "Backend", "Config", "ConfigError", "EnvConf", "FidelityConf",
    "GoalSelection", "HerConf", "ProfileConf", "RewardMode", "arm_params", "backends_help", "compose_config",
    "env_kwargs", "launcher_choices", "normalize_overrides", "to_config", "validate",
]
