"""Readings (``conf/reading/<name>.yaml``) that cannot be combined: refused before a run is composed.

Each reading file declares the keys it sets (everything but its ``readings.<name>: true`` flag).
A selection ``reading=[a,b]`` is refused when

* two readings set the same key to different values (``clamp-stops`` and ``soft-joint-limits``
  both set ``arm.joint_stops``): Hydra would apply the last one and record both;
* a reading is named twice (``reading=[baseline,baseline]``);
* ``baseline`` (the defaults, unchanged) is combined with a reading that changes them;
* the command line sets a key a selected reading sets, to another value (``reading=clamp-stops
  arm.joint_stops=soft``): the run would be recorded under the reading without its setting.

Two readings that set a key to the same value agree, and are combined. ``reading=[]`` selects no
reading: the defaults, the same runs as ``reading=baseline`` (conf/config.yaml's default is ``[]``).
"""

from __future__ import annotations

import functools
import importlib.resources
from collections.abc import Iterable, Sequence
from typing import Any

import yaml

from armrepro.config import CONFIG_MODULE, ConfigError, normalize_overrides

BASELINE = "baseline"
#: The key under which every reading records itself (not a setting).
FLAG_KEY = "readings"


def _flat(node: Any, prefix: str = "") -> Iterable[tuple[str, Any]]:
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _flat(v, f"{prefix}{k}.")
    else:
        yield prefix.rstrip("."), node


@functools.cache
def reading_settings(name: str) -> dict[str, Any]:
    """The dotted keys ``conf/reading/<name>.yaml`` sets and their values (its ``readings`` flag left out)."""
    path = importlib.resources.files(CONFIG_MODULE).joinpath("reading", f"{name}.yaml")
    if not path.is_file():  # an unknown reading: armrepro.cli.overrides.check_overrides names the choices
        return {}
    data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    return {k: v for k, v in _flat(data) if k.split(".")[0] != FLAG_KEY}


def check_selection(names: Sequence[str]) -> None:
    """Raise ConfigError if the readings ``names`` (one ``reading=[...]`` value) cannot be combined."""
    shown = f"reading=[{','.join(names)}]"
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise ConfigError(f"reading '{n}' is named twice in {shown}: name each reading once")
        seen.add(n)
    if BASELINE in seen and len(seen) > 1:
        others = ",".join(n for n in names if n != BASELINE)
        raise ConfigError(f"reading 'baseline' is the defaults unchanged and cannot be combined with other "
                          f"readings in {shown}: drop it (reading=[{others}])")
    setter: dict[str, tuple[str, Any]] = {}
    for n in names:
        for key, value in reading_settings(n).items():
            if key in setter and setter[key][1] != value:
                first, old = setter[key]
                raise ConfigError(f"readings '{first}' and '{n}' conflict in {shown}: both set config key "
                                  f"'{key}' ({first}: {old!r}, {n}: {value!r}), and only one can hold; "
                                  f"choose one of them")
            setter.setdefault(key, (n, value))


def _selections(ov: Any) -> list[list[str]]:
    """The reading lists an override of the ``reading`` group selects (one per sweep element)."""
    if ov.is_sweep_override():  # a typed-out list (a,b or choice(a,b)); glob(*) selects one reading per job
        value = ov.value()
        values = [getattr(v, "text", v) for v in value.list] if hasattr(value, "list") else []
    else:
        values = [ov.value()]
    out = []
    for v in values:
        if isinstance(v, list):
            out.append([str(getattr(e, "text", e)) for e in v])
        elif v is not None:
            out.append([str(v)])
    return out


def check_readings(overrides: Sequence[str]) -> None:
    """Raise ConfigError for a ``reading=`` override (or sweep element) whose readings cannot be combined."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(normalize_overrides(list(overrides)))
    except HydraException:
        return  # Hydra reports its own parse errors
    selections = [names for ov in parsed if ov.key_or_group == "reading" and ov.package is None
                  and not ov.is_delete() for names in _selections(ov)]
    for names in selections:
        check_selection(names)
    for ov in parsed:  # a key a selected reading sets, set otherwise on the command line
        if ov.package is not None or ov.is_hydra_override() or ov.key_or_group == "reading":
            continue
        values = _plain_values(ov)
        for names in selections:
            for n in names:
                want = reading_settings(n).get(ov.key_or_group, _ABSENT)
                other = [v for v in values if want is not _ABSENT and not _same(v, want)]
                if other:
                    raise ConfigError(f"config key '{ov.key_or_group}' is set to {other[0]!r} on the command line, "
                                      f"but reading '{n}' sets it to {want!r}: the run would be recorded under the "
                                      f"reading without its setting; drop reading '{n}' or the override "
                                      f"{ov.input_line or ov.key_or_group}")


_ABSENT = object()


def _same(a: Any, b: Any) -> bool:
    """Equal as config values (1 == 1.0; 'soft' == 'soft'; a quoted string by its text)."""
    a, b = getattr(a, "text", a), getattr(b, "text", b)
    numbers = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (a, b))
    if numbers:
        return float(a) == float(b)
    return a == b or str(a) == str(b)


def _plain_values(ov: Any) -> list[Any]:
    """The values an override sets (each typed-out element of a sweep); [] for ranges and deletions."""
    if ov.is_delete():
        return []
    if ov.is_sweep_override():
        value = ov.value()
        return list(value.list) if hasattr(value, "list") else []
    return [ov.value()]


__all__ = ["BASELINE", "check_readings", "check_selection", "reading_settings"]
