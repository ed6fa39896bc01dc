"""Upper bounds of a run's numbers, with the physical reason each one has (docs/model.md, "Ranges of the values").

``armrepro.config.validate`` checks that every number is finite and gives most of them a lower
bound; :func:`check_bounds` adds what it leaves open: strength as a fraction of the able-bodied
maximum force, rewards for which float32 critics stay finite, learning rates, noise scales, the
arm's anthropometry and muscle constants, and every integer (budgets, buffers, networks, seeds).
A value outside its range raises ``ConfigError`` in validate's words: ``config key 'strength' must be a finite number in
(0, 2] (...), got 5``.

The anthropometric bounds (:data:`HUMAN_BOUNDS`: body mass, height, muscle forces and fibre lengths)
describe adult humans; ``ARMREPRO_OTHER_ARM=1`` in the environment lifts them for another body
(docs/model.md, "Plugging in another arm"). The numerical bounds stay.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from armrepro.arm.params import N_MUSCLES, WINTER_FOREARM_LENGTH, WINTER_HAND_LENGTH
from armrepro.config import FLOAT32_MAX, Config, ConfigError, _g, _number

#: The environment variable that lifts :data:`HUMAN_BOUNDS` (an arm that is not a human's).
OTHER_ARM_ENV = "ARMREPRO_OTHER_ARM"
#: Muscle strength: a fraction of the able-bodied maximum isometric forces (docs/model.md).
STRENGTH_MAX = 2.0
#: Seeds per condition: 8x the paper's 32. backend=batched holds a condition's seeds in one process
#: (a 32-seed paper batch peaks at 570-860 MB RSS, README), so 256 seeds need about 7 GB.
N_SEEDS_MAX = 256
#: Adam moves each weight by about the learning rate per step; the paper's rates are 1e-4 .. 1e-3.
LEARNING_RATE_MAX = 1.0


@dataclass(frozen=True)
class Bound:
    """The range of one config key (an element of a list key: each element), with its unit and reason."""

    key: str
    lo: float
    hi: float
    unit: str = ""
    why: str = ""
    lo_open: bool = False
    hi_open: bool = False


_LR = "Adam moves each weight by about the learning rate per step: above 1 a step outgrows the initial weights"
_NOISE = "std on the normalised [-1, 1] action: above 10 the action is almost always clipped to a bound"

#: Bounds that hold for any arm (numerics, time scales, probabilities).
BOUNDS: tuple[Bound, ...] = (
    Bound("strength", 0, STRENGTH_MAX, "", "a fraction of the able-bodied maximum muscle force: the paper "
          "uses 1 and 0.5; above 2 no trained human arm is meant, and forward Euler with 1 ms sub-steps loses "
          "its stability margin (fastest eigenvalue -536 1/s x strength, docs/model.md)", lo_open=True),
    Bound("algo.learning_rate", 0, LEARNING_RATE_MAX, "", _LR, lo_open=True),
    Bound("algo.actor_lr", 0, LEARNING_RATE_MAX, "", _LR + "; null = algo.learning_rate", lo_open=True),
    Bound("algo.critic_lr", 0, LEARNING_RATE_MAX, "", _LR + "; null = algo.learning_rate", lo_open=True),
    Bound("algo.target_policy_noise", 0, 10, "", _NOISE),
    Bound("algo.target_noise_clip", 0, 10, "", "a clip of the target noise on the [-1, 1] action: above 10 it "
          "never acts"),
    Bound("algo.fidelity.obs_clip", 0, FLOAT32_MAX, "", "the network inputs are float32; null = no clip",
          lo_open=True),
    Bound("arm.t_act", 0, 1, "s", "human activation time constants are 5-100 ms; one reach lasts 1 s",
          lo_open=True),
    Bound("arm.t_deact", 0, 1, "s", "human deactivation time constants are 20-100 ms; one reach lasts 1 s",
          lo_open=True),
    Bound("arm.dt", 0, 1, "s", "the control period (paper: 20 ms); one reach lasts about 1 s", lo_open=True),
    Bound("arm.fl_width", 0, 2, "", "width of the Gaussian force-length curve in L_opt (0.45-0.63 in muscle "
          "models): above 2 it is flat over every fibre length", lo_open=True),
    Bound("arm.fv_a_hill", 0, 2, "", "Hill's curvature constant a/F0 (0.1-0.5 in muscle)", lo_open=True),
    Bound("arm.fv_g_max", 1, 3, "", "the eccentric force plateau in F0: 1.4-1.8 measured", lo_open=True),
    Bound("arm.vmax_per_lopt", 0, 50, "1/s", "maximum shortening velocity: 2-25 L_opt/s in human fibres",
          lo_open=True),
    Bound("arm.pee_slack", 0, 3, "L_opt", "no posture of the arm stretches a fibre to 3 L_opt", lo_open=True),
    Bound("arm.pee_stiffness", 0, 1000, "F_max", "per squared normalised stretch: at 1000 the passive force "
          "reaches its cap within 0.03 L_opt, a wall rather than a spring", lo_open=True),
    Bound("arm.pee_cap", 0, 5, "F_max", "passive muscle tissue tears at 2-3 F_max"),
    Bound("arm.joint_damping", 0, 100, "N m s/rad", "DAS3's joints have 1; at 100 a joint's time constant "
          "(inertia 0.025 kg m^2 / damping) is below the 1 ms Euler sub-step"),
    Bound("arm.limit_timeconst", 0, 1, "s", "MuJoCo's default is 0.02 s; a slower constraint holds no limit "
          "within a 1 s reach", lo_open=True),
    Bound("arm.limit_dampratio", 0, 10, "", "MuJoCo's default is 1 (critical damping)", lo_open=True),
)

#: Bounds of adult human anthropometry (lifted by ``ARMREPRO_OTHER_ARM=1``).
HUMAN_BOUNDS: tuple[Bound, ...] = (
    Bound("arm.body_mass", 20, 650, "kg", "adult human body mass (the heaviest recorded about 635 kg); "
          f"{OTHER_ARM_ENV}=1 for another body"),
    Bound("arm.height", 0.5, 2.75, "m", "adult human height (0.55-2.72 m recorded); Winter's segment ratios "
          f"are of adults; {OTHER_ARM_ENV}=1 for another body"),
    Bound("arm.f_max", 0, 10000, "N", "one muscle's maximum isometric force at strength 1: the whole deltoid "
          f"is about 2000 N, the quadriceps below 10 kN; {OTHER_ARM_ENV}=1 for another body", lo_open=True),
    Bound("arm.l_opt", 0, 0.5, "m", "optimal fibre length: the longest human fibres (sartorius) are about "
          f"0.5 m; {OTHER_ARM_ENV}=1 for another body", lo_open=True),
)

#: The elements of ``arm.limit_solimp`` (d_min, d_max, width [rad], midpoint, power): check_solimp orders
#: them; these bound width and power, which it leaves open.
SOLIMP_BOUNDS: tuple[tuple[int, str, float, float, str, str], ...] = (
    (2, "width", 0, math.pi, "rad", "the transition zone of a soft limit lies within half a turn"),
    (4, "power", 1, 100, "", "MuJoCo's default is 2"),
)

#: Steps of one run at most: 100x the paper's 100 000 (55 simulated hours; a 32-seed TD3 batch of the paper
#: budget takes about an hour on 2 cores, README "Cost", so this is about four days per condition).
TIMESTEPS_MAX = 10_000_000
#: Replay capacity at most: 20x the paper's 50 000. The buffer is allocated whole, about 100 bytes per
#: transition and seed, so a 32-seed batch holds 3.2 GB at this bound.
BUFFER_MAX = 1_000_000

#: Integer keys: (key, lo, hi, unit, why); the lower bounds are validate's.
INT_BOUNDS: tuple[tuple[str, int, int, str, str], ...] = (
    ("profile.total_timesteps", 1, TIMESTEPS_MAX, "env steps", "100x the paper's 100 000 steps, about four days "
     "of a 32-seed TD3 batch on 2 cores"),
    ("profile.eval_every", 1, TIMESTEPS_MAX, "env steps", "at most the longest run"),
    ("profile.n_eval_reaches", 1, 10_000, "", "100x the paper's 100 reaches per evaluation, each logged step by step"),
    ("algo.buffer_size", 1, BUFFER_MAX, "transitions", "allocated whole, ~100 B per transition and seed: "
     "20x the paper's 50 000"),
    ("her.buffer_size", 1, BUFFER_MAX, "transitions", "allocated whole, ~100 B per transition and seed: "
     "100x the paper's 10 000; null = algo.buffer_size"),
    ("algo.batch_size", 1, 8192, "", "64x the paper's 128 samples per gradient step"),
    ("algo.gradient_steps", -1, 10_000, "", "per training phase (the paper: 50 or 100 per 100 env steps); "
     "-1 = as many as env steps"),
    ("algo.learning_starts", 0, TIMESTEPS_MAX, "env steps", "a warm-up longer than the longest run never trains"),
    ("algo.policy_delay", 1, 100, "", "critic updates per actor update (TD3: 2)"),
    ("algo.n_critics", 1, 4, "", "TD3 has 2; every critic and its target are in model.zip (armrepro.storage.model_zip "
     "caps policy.pth at 512 MiB)"),
    ("her.n_sampled_goal", 1, 100, "", "relabelled goals per transition (the paper: 4)"),
    ("env.n_sub", 1, 1000, "", "Euler sub-steps per 20 ms control step (20 by default; 1000 = 20 us, 50x slower)"),
    ("torch_threads", 1, 1024, "", "threads per run (1 by default: determinism and speed)"),
)
#: The hidden layers of the networks: at most this many, each of at most this many units. The largest
#: policy.pth they allow (2 actors and 8 critics of 8 x 1024^2 float32 weights, ~320 MiB) stays below
#: armrepro.storage.model_zip.POLICY_MAX_BYTES, which refuses a larger one before it is inflated.
NET_LAYERS_MAX, NET_UNITS_MAX = 8, 1024

#: Integer keys without an upper bound of their own here, and why that is safe.
INT_CROSS_FIELD: dict[str, str] = {
    "algo.train_freq": "profile.total_timesteps must be a multiple of it (validate), so it is at most the run",
    "profile.n_seeds": "in [1, N_SEEDS_MAX] (check_n_seeds)",
    "seed": "numpy's seeding range, [0, 2**32 - 1] (validate)",
}

#: Float keys without an upper bound of their own here, and why that is safe.
CROSS_FIELD: dict[str, str] = {
    "env.goal_low": "bounded above by env.goal_high (validate names env.goal_high)",
    "env.step_reward": "bounded with env.target_reward and env.activation_weight (:func:`reward_bound`)",
    "env.target_reward": "bounded with env.step_reward and env.activation_weight (:func:`reward_bound`)",
    "env.activation_weight": "bounded with env.step_reward and env.target_reward (:func:`reward_bound`)",
    "arm.endpoint_from_elbow": "bounded by the fingertip, (0.146 + 0.108) x arm.height (Winter)",
    "arm.dt": "<= 1 s here, but validate checks env.timeout (one control step .. the whole run) first, and "
              "a huge control period fails there, naming env.timeout",
}


def _human_bounds_apply() -> bool:
    return os.environ.get(OTHER_ARM_ENV, "").strip() not in ("1", "true", "yes")


def _get(c: Any, key: str) -> Any:
    for part in key.split("."):
        c = getattr(c, part)
    return c


def _check(c: Config, b: Bound) -> None:
    value = _get(c, b.key)
    if isinstance(value, (list, tuple)):
        for v in value:
            if not (isinstance(v, (int, float)) and b.lo <= v <= b.hi and (not b.lo_open or v > b.lo)):
                _number(b.key, v, b.lo, b.hi, lo_open=b.lo_open, hi_open=b.hi_open, unit=b.unit,
                        why=f"each element; {b.why}")
        return
    _number(b.key, value, b.lo, b.hi, lo_open=b.lo_open, hi_open=b.hi_open, unit=b.unit, why=b.why,
            null=value is None)


def reward_bound(c: Config) -> float:
    """The largest |reward| of one step for which the critics' float32 arithmetic stays finite.

    A critic's value reaches |r| times the horizon H = min(1 / (1 - gamma), profile.total_timesteps)
    steps; its loss squares the TD error and sums it over a batch, so (|r| H)^2 x algo.batch_size must
    stay below float32's largest 3.4e38 (this also keeps a whole training's return finite).
    """
    gamma, steps = float(c.algo.gamma), int(c.profile.total_timesteps)
    horizon = min(1.0 / (1.0 - gamma) if gamma < 1 else math.inf, float(steps))
    return math.sqrt(FLOAT32_MAX / max(1, int(c.algo.batch_size))) / max(1.0, horizon)


def _check_rewards(c: Config) -> None:
    e = c.env
    terms = {"env.step_reward": abs(e.step_reward), "env.target_reward": abs(e.target_reward),
             "env.activation_weight": e.activation_weight * math.sqrt(N_MUSCLES)}
    bound = reward_bound(c)
    if sum(terms.values()) <= bound:
        return
    key = max(terms, key=terms.__getitem__)
    room = max(0.0, bound - sum(v for k, v in terms.items() if k != key))
    why = (f"the largest reward of a step, |env.step_reward| + |env.target_reward| + env.activation_weight x "
           f"sqrt({N_MUSCLES}), must be <= {_g(bound)}: a critic's value reaches it times the horizon "
           f"min(1 / (1 - algo.gamma), profile.total_timesteps), and its squared TD error summed over "
           f"algo.batch_size={c.algo.batch_size} samples must stay below float32's largest, 3.4e38")
    if key == "env.activation_weight":
        _number(key, e.activation_weight, 0, room / math.sqrt(N_MUSCLES), why=why)
    else:
        _number(key, getattr(e, key.split(".")[1]), -room, room, why=why)


def _check_solimp(c: Config) -> None:
    values = list(c.arm.limit_solimp)
    for i, name, lo, hi, unit, why in SOLIMP_BOUNDS:
        v = values[i]
        if not lo <= v <= hi:
            raise ConfigError(f"config key 'arm.limit_solimp' must have its {name} (element {i}) in "
                              f"[{_g(lo)}, {_g(hi)}]{f' [{unit}]' if unit else ''} ({why}), got {c.arm.limit_solimp!r}")


def _check_endpoint(c: Config) -> None:
    fingertip = (WINTER_FOREARM_LENGTH + WINTER_HAND_LENGTH) * float(c.arm.height)
    _number("arm.endpoint_from_elbow", c.arm.endpoint_from_elbow, 0, fingertip, lo_open=True, unit="m",
            why=f"the hand's endpoint lies between the elbow and the fingertip, (0.146 + 0.108) x arm.height = "
                f"{_g(fingertip)} m (Winter)")


def check_n_seeds(value: Any, key: str = "profile.n_seeds") -> None:
    """Require 1 <= n_seeds <= :data:`N_SEEDS_MAX` (before a sweep is expanded or a batch allocated)."""
    _number(key, value, 1, N_SEEDS_MAX, integer=True,
            why=f"seeds per condition: 8x the paper's 32; backend=batched trains a condition's seeds in one "
                f"process, about 25 MB each (a 32-seed batch peaks at 570-860 MB), so {N_SEEDS_MAX} need ~7 GB")


def _check_ints(c: Config) -> None:
    for key, lo, hi, unit, why in INT_BOUNDS:
        value = _get(c, key)
        _number(key, value, lo, hi, integer=True, unit=unit, why=why, null=value is None)
    arch = list(c.algo.net_arch)
    if len(arch) > NET_LAYERS_MAX or any(n > NET_UNITS_MAX for n in arch):
        raise ConfigError(f"config key 'algo.net_arch' must be at most {NET_LAYERS_MAX} hidden layers of at most "
                          f"{NET_UNITS_MAX} units (the paper's networks are [64, 64]; every weight is in "
                          f"model.zip), got {arch!r}")


def check_bounds(c: Config, bounds: Sequence[Bound] | None = None) -> Config:
    """Raise ConfigError for the first number of ``c`` beyond its upper bound (``c`` passed validate)."""
    check_n_seeds(c.profile.n_seeds)
    _check_ints(c)
    for b in bounds if bounds is not None else BOUNDS:
        _check(c, b)
    if _human_bounds_apply():
        for b in HUMAN_BOUNDS:
            _check(c, b)
    _check_endpoint(c)
    _check_solimp(c)
    _check_rewards(c)
    return c


__all__ = ["BOUNDS", "BUFFER_MAX", "CROSS_FIELD", "HUMAN_BOUNDS", "INT_BOUNDS", "INT_CROSS_FIELD", "NET_LAYERS_MAX",
           "NET_UNITS_MAX", "TIMESTEPS_MAX", "LEARNING_RATE_MAX", "N_SEEDS_MAX", "OTHER_ARM_ENV",
           "STRENGTH_MAX", "Bound", "check_bounds", "check_n_seeds", "reward_bound"]
