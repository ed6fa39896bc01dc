"""A run's config composed: Hydra's Compose API on ``armrepro.conf``, the result typed and validated, and what
the env and the arm take from it.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from dataclasses import fields, is_dataclass, replace
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from armrepro.config.schema import CONFIG_MODULE, CONFIG_NAME, VERSION_BASE, Config
from armrepro.config.validation import ConfigError, arm_params, validate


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


def env_kwargs(c: Config, **env: Any) -> dict[str, Any]:
    """Keyword arguments for ``ArmReachEnv`` (config, strength, params); ``env`` replaces env fields."""
    return {"config": replace(c.env, **env), "strength": float(c.strength), "params": arm_params(c)}


__all__ = ["compose_config", "env_kwargs", "normalize_overrides", "to_config"]
