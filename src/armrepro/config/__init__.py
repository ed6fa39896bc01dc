"""Typed configuration of a run: schemas (Hydra ConfigStore), their validation and the composition of a run config.

The YAML under ``conf/`` (packaged as ``armrepro.conf``) is merged into the dataclasses of
:mod:`~armrepro.config.schema`, so a typo'd key, a wrong type or a bad enum value fails at composition
with a message naming the key; :mod:`~armrepro.config.registration` registers the schema and the
``--help`` resolvers with Hydra; cross-field rules that a type cannot express are
:mod:`~armrepro.config.validation`'s; :mod:`~armrepro.config.composition` composes and checks a run's
config (:func:`compose_config`, :func:`to_config`). Everything is importable from ``armrepro.config``.

Keep this package light: DVC and the tests import it. No torch / stable-baselines3 / numba here.
"""

from armrepro.config import registration as _registration  # noqa: F401  (registers base_config and the resolvers)
from armrepro.config.composition import compose_config, env_kwargs, normalize_overrides, to_config
from armrepro.config.registration import DEFAULT_LAUNCHER, backends_help, launcher_choices
from armrepro.config.schema import (
    ARM_FIELDS,
    BACKEND_HELP,
    CONFIG_MODULE,
    CONFIG_NAME,
    HER_ONLY_KEYS,
    NON_RESULT_KEYS,
    VERSION_BASE,
    AlgoConf,
    AlgoName,
    ArmConf,
    Backend,
    Config,
    EnvConf,
    EvalConf,
    EvalStart,
    FidelityConf,
    GoalSelection,
    HerConf,
    ProfileConf,
    RewardMode,
)
from armrepro.config.validation import (  # the number checks are shared with armrepro.validation.bounds
    FLOAT32_MAX,
    JOINT_ANGLE_LIMIT,
    SEED_MAX,
    ConfigError,
    _g,
    _number,
    _numbers,
    _require,
    arm_params,
    validate,
)

__all__ = [
    "ARM_FIELDS", "BACKEND_HELP", "CONFIG_MODULE", "CONFIG_NAME", "DEFAULT_LAUNCHER", "FLOAT32_MAX", "HER_ONLY_KEYS",
    "JOINT_ANGLE_LIMIT", "NON_RESULT_KEYS", "SEED_MAX", "VERSION_BASE",
    "AlgoConf", "AlgoName", "ArmConf", "Backend", "Config", "ConfigError", "EnvConf", "EvalConf", "EvalStart",
    "FidelityConf", "GoalSelection", "HerConf", "ProfileConf", "RewardMode", "arm_params", "backends_help",
    "compose_config", "env_kwargs", "launcher_choices", "normalize_overrides", "to_config", "validate",
]
