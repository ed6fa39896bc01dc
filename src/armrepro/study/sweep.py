"""A sweep's jobs from its override strings, and Hydra's own command-line flags, with Hydra's public API only.

:func:`split_jobs` expands ``key=a,b`` and ``key=range(0,4)`` overrides into the cartesian product of jobs
exactly as Hydra's basic sweeper does (a later override of a key replaces an earlier one; the order of
the keys is their first appearance), so the CLI's plan, the progress line and the stages name the same
runs as the jobs Hydra launches (``tests/test_study_plan.py`` checks it against the sweeper itself).
:func:`hydra_flags` parses a command line as ``@hydra.main`` does: its flags, then the overrides.
:func:`grid_axis` reads one axis of a profile's study grid (``conf/sweep/grid.yaml``, the one definition of the
study's algorithms and HER choices, and ``conf/sweep/strengths/<profile>.yaml``, of its muscle strengths);
:func:`study_strengths` is its strength axis.
"""

from __future__ import annotations

import argparse
import functools
import importlib.resources
import itertools
from collections.abc import Sequence

#: The study's grid: a config group file of the packaged config (``conf/sweep/grid.yaml``).
GRID_FILE = ("sweep", "grid.yaml")
#: The config group of the grid's strength axis, one file per profile (``conf/sweep/strengths/<profile>.yaml``).
STRENGTHS_GROUP = ("sweep", "strengths")

#: Hydra's command-line flags (hydra-core 1.3's ``@hydra.main``): (names, argparse keywords)
HYDRA_FLAGS: tuple[tuple[tuple[str, ...], dict], ...] = (
    (("--help", "-h"), {"action": "store_true"}),
    (("--hydra-help",), {"action": "store_true"}),
    (("--version",), {"action": "store_true"}),
    (("--cfg", "-c"), {"choices": ["job", "hydra", "all"]}),
    (("--resolve",), {"action": "store_true"}),
    (("--package", "-p"), {}),
    (("--run", "-r"), {"action": "store_true"}),
    (("--multirun", "-m"), {"action": "store_true"}),
    (("--shell-completion", "-sc"), {"action": "store_true"}),
    (("--config-path", "-cp"), {}),
    (("--config-name", "-cn"), {}),
    (("--config-dir", "-cd"), {}),
    (("--experimental-rerun",), {}),
    (("--info", "-i"), {"const": "all", "nargs": "?",
                        "choices": ["all", "config", "defaults", "defaults-tree", "plugins", "searchpath"]}),
)


def hydra_flags(argv: Sequence[str]) -> argparse.Namespace:
    """``argv`` parsed as Hydra parses it: its flags (``multirun``, ``cfg``, ``info``, ...) and ``overrides``.

    Raises SystemExit (argparse's) for a flag Hydra cannot parse either.
    """
    ap = argparse.ArgumentParser(add_help=False, prog="armrepro")
    ap.add_argument("overrides", nargs="*")
    for names, kwargs in HYDRA_FLAGS:
        ap.add_argument(*names, **kwargs)
    return ap.parse_args(list(argv))


def split_jobs(overrides: Sequence[str]) -> list[list[str]]:
    """Every job of a basic-sweeper sweep of ``overrides`` (``["seed=range(0,2)", "algo=ddpg,td3"]``), in launch order.

    Each job is its list of ``key=value`` overrides. Only discrete sweeps (lists, ``range``, ``choice``)
    are supported, as by Hydra's basic sweeper; an interval sweep raises ValueError.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    final: dict[str, list[str]] = {}
    for o in OverridesParser.create().parse_overrides(list(overrides)):
        key = o.get_key_element()
        if o.is_sweep_override():
            if not o.is_discrete_sweep():
                raise ValueError(f"{key}: the basic sweeper sweeps lists, range() and choice(), not intervals")
            final[key] = [f"{key}={v}" for v in o.sweep_string_iterator()]
        else:
            final[key] = [f"{key}={o.get_value_element_as_str()}"]
    return [list(job) for job in itertools.product(*final.values())]


@functools.cache
def grid_axis(key: str, profile: str = "paper") -> tuple[str, ...]:
    """The values of axis ``key`` of ``profile``'s study grid, as the sweeper gives them.

    The axes are those of ``conf/sweep/grid.yaml`` and ``conf/sweep/strengths/<profile>.yaml``:
    ``grid_axis("strength")`` is ``("0.5", "1.0")``, ``grid_axis("strength", "quick")`` is ``("1.0",)``.
    KeyError for a key the grid does not sweep or a profile with no strengths file; an axis with an
    interpolation (``seed: range(0,${profile.n_seeds})``) depends on the profile: ValueError.
    """
    import yaml

    from armrepro.config import CONFIG_MODULE

    conf = importlib.resources.files(CONFIG_MODULE)
    strengths = conf.joinpath(*STRENGTHS_GROUP, f"{profile}.yaml")
    if not strengths.is_file():
        raise KeyError(f"profile {profile!r} has no strength axis: {'/'.join((*STRENGTHS_GROUP, profile))}.yaml")
    axes = {**(yaml.safe_load(conf.joinpath(*GRID_FILE).read_text()) or {}),
            **(yaml.safe_load(strengths.read_text()) or {})}
    value = str(axes[key])
    if "${" in value:
        raise ValueError(f"grid axis {key!r} depends on the composed config ({value}): compose it instead")
    return tuple(job[0].split("=", 1)[1] for job in split_jobs([f"{key}={value}"]))


def study_strengths(profile: str = "paper") -> tuple[float, ...]:
    """``profile``'s muscle strengths [-, fraction of F_max], in the grid's order (``conf/sweep/strengths/``)."""
    return tuple(float(v) for v in grid_axis("strength", profile))


__all__ = ["GRID_FILE", "HYDRA_FLAGS", "STRENGTHS_GROUP", "grid_axis", "hydra_flags", "split_jobs", "study_strengths"]
