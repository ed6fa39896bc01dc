"""A key given twice on the command line (``seed=0 seed=1``): refused, since Hydra silently keeps the last."""

from __future__ import annotations

from collections.abc import Sequence

from armrepro.config import ConfigError, normalize_overrides


def check_duplicate_keys(overrides: Sequence[str]) -> None:
    """Raise ConfigError naming the first key (or config group) that two overrides set."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(normalize_overrides(list(overrides)))
    except HydraException:
        return  # Hydra reports its own parse errors
    first: dict[tuple[str, str | None], str] = {}
    for ov in parsed:
        where = (ov.key_or_group, ov.package)
        line = ov.input_line or ov.key_or_group
        if where in first:
            raise ConfigError(f"config key '{ov.key_or_group}' is given twice on the command line ({first[where]} "
                              f"and {line}): give it once (a sweep's values go in one override, "
                              f"{ov.key_or_group}=a,b)")
        first[where] = line


__all__ = ["check_duplicate_keys"]
