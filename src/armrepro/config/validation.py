"""The checks of a config that its types cannot express: every number finite and in its physical range, the
cross-field rules; :class:`ConfigError` names the key (``config key 'strength' must be ..., got -1``).

:func:`validate` runs before anything is written (``armrepro.config.composition.to_config`` calls it). The
upper bounds are ``armrepro.validation.bounds``', beside it.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict
from typing import Any

from hydra.errors import CompactHydraException

from armrepro.algorithms import ALGORITHMS, batched_names
from armrepro.arm.params import JOINT_STOPS, MUSCLE_CODES, N_MUSCLES, ArmParams, check_solimp
from armrepro.config.schema import AlgoConf, AlgoName, Backend, Config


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


def arm_params(c: Config) -> ArmParams:
    """The run's ``ArmParams``: ``c.arm`` at ``c.strength``; a bad value fails naming the field."""
    try:
        return ArmParams(strength=float(c.strength), **asdict(c.arm))
    except (TypeError, ValueError) as err:
        raise ConfigError(f"config group 'arm': {err}") from err


__all__ = ["FLOAT32_MAX", "JOINT_ANGLE_LIMIT", "SEED_MAX", "ConfigError", "arm_params", "validate"]
