"""The typed schema of a run's config: the dataclasses Hydra merges the YAML of ``conf/`` into, and their enums.

A typo'd key, a wrong type or a bad enum value fails at composition with a message naming the key;
the rules a type cannot express are :mod:`armrepro.config.validation`'s. Light: no torch / numba here.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field, fields, make_dataclass
from enum import StrEnum
from typing import Any, Optional

from omegaconf import MISSING

from armrepro.algorithms import ALGORITHMS
# armrepro.arm.params and armrepro.task.settings are light (numpy only): the kernel and the env load lazily.
from armrepro.arm.params import DEFAULT_STRENGTH, ArmParams
from armrepro.paths import RUNS_ROOT
from armrepro.task.settings import EnvConf, RewardMode

#: The packaged YAML that fills the schema (``conf/``, the package ``armrepro.conf``), its primary config and
#: the Hydra version base armrepro composes with.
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


__all__ = ["ARM_FIELDS", "BACKEND_HELP", "CONFIG_MODULE", "CONFIG_NAME", "HER_ONLY_KEYS", "NON_RESULT_KEYS",
           "VERSION_BASE", "AlgoConf", "AlgoName", "ArmConf", "Backend", "Config", "EnvConf", "EvalConf", "EvalStart",
           "FidelityConf", "GoalSelection", "HerConf", "ProfileConf", "RewardMode"]
