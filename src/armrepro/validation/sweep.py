"""The size of a ``-m`` sweep, counted from its axes before Hydra expands it (so nothing is allocated or written).

Hydra's basic sweeper builds the list of every job's overrides before the first job starts:
``profile.n_seeds=100000000`` would take gigabytes, and an empty axis (``seed=range(0,-5)``,
``profile.n_seeds=0``) a sweep of zero jobs that ends with exit status 0. :func:`check_sweep` counts
each axis arithmetically (a ``range`` by its bounds, a list by its length) on the grid of
``conf/sweep/grid.yaml`` and ``conf/sweep/strengths/<profile>.yaml`` with the command line's axes in place
of the grid's, and refuses

* ``profile.n_seeds`` outside [1, :data:`~armrepro.validation.bounds.N_SEEDS_MAX`];
* a sweep of no run;
* a sweep of more than :data:`MAX_SWEEP_RUNS` runs, the machine budget (below);
* an ``out_root`` that is a file (the sweeper writes ``multirun.yaml`` into it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from armrepro.config import CONFIG_MODULE, CONFIG_NAME, VERSION_BASE, ConfigError, normalize_overrides
from armrepro.validation.bounds import check_n_seeds
from armrepro.validation.paths import check_out_root

#: The paper's grid: 4 algorithms x 2 strengths x 32 seeds.
PAPER_GRID_RUNS = 256
#: Runs of one ``-m`` sweep at most: 16 paper grids. The paper grid trains in about 1.4 h with
#: backend=batched and 7.7 h with sb3 on 2 cores (README, "Cost"), so this is about a day (batched)
#: to five days (sb3) of this machine; a larger study is several sweeps.
MAX_SWEEP_RUNS = 16 * PAPER_GRID_RUNS


def axis_size(ov: Any) -> int | None:
    """How many values an override sweeps (1 if it is no sweep), without listing them; None if unknown."""
    if not ov.is_sweep_override():
        return 1
    value = ov.value()
    if hasattr(value, "start") and hasattr(value, "stop") and hasattr(value, "step"):  # range(start, stop[, step])
        start, stop, step = value.start, value.stop, value.step
        if not step:
            return None  # Hydra refuses a zero step itself
        if all(isinstance(v, int) for v in (start, stop, step)):
            return len(range(start, stop, step))
        return max(0, math.ceil((stop - start) / step))
    if hasattr(value, "list"):  # a,b,c and choice(a,b,c): typed out, so short
        return len(value.list)
    return None  # glob(...) and the like: left to Hydra


def _compose(overrides: list[str]) -> Any:
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return compose(CONFIG_NAME, overrides=overrides, return_hydra_config=True)
    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        return compose(CONFIG_NAME, overrides=overrides, return_hydra_config=True)


def _values(ov: Any) -> list[Any]:
    """The values of an override that is no sweep or a typed-out list (never a range)."""
    if not ov.is_sweep_override():
        return [ov.value()]
    value = ov.value()
    return [getattr(v, "text", v) for v in value.list] if hasattr(value, "list") else []


def _seed_axes(parsed: list[Any], fixed: list[str]) -> list[tuple[str, str]]:
    """The grid's axes (key, sweep text), one list per value of a swept profile or profile.n_seeds (the seed axis
    follows them), with ``profile.n_seeds`` checked for each."""
    from hydra.errors import HydraException
    from omegaconf import OmegaConf

    variants: list[list[str]] = [[]]
    for key in ("profile", "profile.n_seeds"):
        for ov in parsed:
            if ov.key_or_group == key and ov.package is None and ov.is_sweep_override():
                variants = [[*v, f"{key}={x}"] for v in variants for x in _values(ov)]
    axes: dict[str, str] = {}
    for extra in variants:
        try:
            cfg = _compose([*fixed, *extra])
        except (HydraException, ValueError, KeyError):
            continue  # the job (or Hydra) reports a config that does not compose
        n_seeds = OmegaConf.select(cfg, "profile.n_seeds")
        check_n_seeds(n_seeds)
        out_root = OmegaConf.select(cfg, "out_root")
        if isinstance(out_root, str):  # Hydra's sweeper writes multirun.yaml into it first
            check_out_root(out_root)
        params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True) or {}
        for k, v in params.items():
            axes.setdefault(str(k), str(v))
            if str(k) == "seed":  # the largest seed axis of the variants
                axes["seed"] = max(axes["seed"], str(v), key=lambda text: _size_of(f"seed={text}") or 0)
    return list(axes.items())


def _size_of(line: str) -> int | None:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    return axis_size(OverridesParser.create().parse_override(line))


def check_sweep(overrides: Sequence[str]) -> int | None:
    """Raise ConfigError for a ``-m`` sweep of no run or of more than :data:`MAX_SWEEP_RUNS`; its size, or None.

    None: the sweep could not be counted (an override Hydra cannot parse, a config that does not
    compose, a ``glob``): Hydra and the jobs report those themselves.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(normalize_overrides(list(overrides)))
    except HydraException:
        return None
    for ov in parsed:  # a typed-out n_seeds value is checked before any composition
        if ov.key_or_group == "profile.n_seeds" and ov.package is None:
            for v in _values(ov):
                check_n_seeds(v)
    fixed = [ov.input_line for ov in parsed if ov.input_line and not ov.is_sweep_override()
             and not ov.is_hydra_override()]
    axes: dict[str, tuple[str, int | None]] = {}
    for key, text in _seed_axes(parsed, fixed):
        line = f"{key}={text}"
        axes[key] = (line, _size_of(line))
    for ov in parsed:  # the command line's axes replace the grid's
        if ov.package is None and not ov.is_hydra_override() and (ov.is_sweep_override() or ov.key_or_group in axes):
            axes[ov.key_or_group] = (ov.input_line or ov.key_or_group, axis_size(ov))
    sizes = {k: n for k, (_, n) in axes.items()}
    empty = [line for line, n in axes.values() if n == 0]
    if empty:
        raise ConfigError(f"the -m sweep has no run: {empty[0]} is empty (range(start, stop) counts from start up "
                          f"to below stop); give at least one value")
    if any(n is None for n in sizes.values()):
        return None
    total = math.prod(n for n in sizes.values() if n is not None)
    if total > MAX_SWEEP_RUNS:
        parts = " x ".join(f"{k} {n}" for k, n in sizes.items() if n != 1)
        raise ConfigError(f"the -m sweep has {total} runs ({parts}), more than the {MAX_SWEEP_RUNS} one sweep may "
                          f"have: 16x the paper's grid of {PAPER_GRID_RUNS} runs, which trains in about 1.4 h with "
                          f"backend=batched and 7.7 h with sb3 on 2 cores; split it into smaller sweeps")
    return total


def _range_values(ov: Any) -> list[Any]:
    """The values of a ``range(start, stop, step)`` override of at most :data:`MAX_SWEEP_RUNS` values, else []."""
    value, n = ov.value(), axis_size(ov)
    if not (hasattr(value, "start") and n is not None and n <= MAX_SWEEP_RUNS):
        return []
    return [value.start + i * value.step for i in range(n)]


def _with(obj: Any, key: str, value: Any) -> Any:
    """A copy of the config dataclass ``obj`` with the dotted ``key`` set to ``value``."""
    from dataclasses import replace

    head, _, rest = key.partition(".")
    return replace(obj, **{head: _with(getattr(obj, head), rest, value) if rest else value})


def check_sweep_values(overrides: Sequence[str]) -> None:
    """Raise ConfigError for a typed-out numeric value of a swept key that a job would refuse (``strength=1,5``).

    Each value is set on the config of the overrides that are no sweep and checked by ``validate`` and
    the upper bounds. If that config does not compose or validate, the jobs report it themselves.
    """
    from dataclasses import fields, is_dataclass

    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    from armrepro.config import compose_config, validate
    from armrepro.validation.bounds import check_bounds

    try:
        parsed = OverridesParser.create().parse_overrides(normalize_overrides(list(overrides)))
    except HydraException:
        return
    swept = [ov for ov in parsed if ov.is_sweep_override() and ov.package is None and not ov.is_hydra_override()
             and (hasattr(ov.value(), "list") or (axis_size(ov) or 0) <= MAX_SWEEP_RUNS)]
    if not swept:
        return
    fixed = [ov.input_line for ov in parsed if ov.input_line and not ov.is_sweep_override()
             and not ov.is_hydra_override()]
    try:
        base = check_bounds(compose_config(fixed))
    except Exception:  # noqa: BLE001 - left to the jobs (and Hydra's messages)
        return
    for ov in swept:
        node, parts = base, ov.key_or_group.split(".")
        for part in parts:  # a key of the schema (a group choice is no dataclass field)
            names = {f.name for f in fields(node)} if is_dataclass(node) else set()
            if part not in names:
                break
            node = getattr(node, part)
        else:
            for v in _values(ov) or _range_values(ov):
                if isinstance(v, (int, float)) and not isinstance(v, bool) and isinstance(node, (int, float)):
                    check_bounds(validate(_with(base, ov.key_or_group, v)))


__all__ = ["MAX_SWEEP_RUNS", "PAPER_GRID_RUNS", "axis_size", "check_sweep", "check_sweep_values"]
