"""A run's ``config.yaml`` read and validated, with one-line errors that name the file.

The file is received with the runs: it may be cut (:data:`REQUIRED_KEYS`), damaged, carry a YAML
tag (``!!python/...``, refused by the safe loader) or keys of another schema. :func:`read_run_config` returns the
validated :class:`~armrepro.config.Config` or raises :class:`RunConfigError` (or, for a value
validation refuses, ``ConfigError``) whose message starts with the file's path.
"""

from __future__ import annotations

from pathlib import Path

from armrepro.config import Config, ConfigError, validate


#: Top-level keys every config.yaml training has written; ``out_root`` comes near the end of the file
#: (``runs.artifacts.to_yaml`` keeps the schema's order), so a file cut short lacks it, and the keys the
#: schema fills with defaults cannot stand in for the lost part.
REQUIRED_KEYS = ("algo", "her", "profile", "env", "arm", "strength", "seed", "backend", "out_root")


#: A run's config.yaml is about 2 KiB; anything above this is not one (and is not read).
CONFIG_MAX_BYTES = 1 << 20


class RunConfigError(ValueError):
    """A run's config.yaml that is not a config training writes; the message is one line naming the file."""


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0][:200]}" if text else type(err).__name__


def read_run_config(path: Path | str) -> Config:
    """The validated Config in ``path`` (a run's config.yaml); RunConfigError / ConfigError naming ``path``."""
    import yaml
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from armrepro.validation.files import ReceivedFileError, check_received

    path = Path(path)
    try:
        check_received(path, CONFIG_MAX_BYTES, "a run's config.yaml")
    except ReceivedFileError as err:
        raise RunConfigError(str(err)) from None
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise RunConfigError(f"{path}: not a run's config (not UTF-8 text at byte {err.start})") from None
    try:
        loaded = OmegaConf.create(text)
    except (yaml.YAMLError, OmegaConfBaseException, ValueError, TypeError) as err:
        raise RunConfigError(f"{path}: not a run's config ({_first_line(err)})") from None
    if not OmegaConf.is_dict(loaded) or not loaded:
        raise RunConfigError(f"{path}: not a run's config (no mapping of config keys; cut or emptied?)")
    lacking = [k for k in REQUIRED_KEYS if k not in loaded]
    if lacking:
        raise RunConfigError(f"{path}: not a whole run's config (lacks {', '.join(lacking)}; cut short?)")
    try:
        obj = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(Config), loaded))
    except (OmegaConfBaseException, ValueError, TypeError) as err:
        raise RunConfigError(f"{path}: not a run's config ({_first_line(err)})") from None
    try:
        return validate(obj)  # type: ignore[arg-type]
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


__all__ = ["CONFIG_MAX_BYTES", "REQUIRED_KEYS", "RunConfigError", "read_run_config"]
