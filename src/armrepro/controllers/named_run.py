"""A run named on the command line of ``replay`` and ``export``: by its directory or by its fields.

    python -m armrepro.controllers.replay outputs/runs/quick/batched/algo=td3/her=True/strength=1.0/seed=0
    python -m armrepro.controllers.replay outputs/runs/quick/batched/algo=td3/her=true/strength=1/seed=0   # same run
    python -m armrepro.controllers.replay --algo td3 --her true --strength 1 --seed 0 [--profile quick] [--backend batched]
                              [--override env.target_radius=0.05]

The fields are spelled as training overrides (``python -m armrepro algo=td3 her=true strength=1 ...``)
and the directory is the one the study's plan gives them (``plan.json`` of the sweep with those
``--override``s, :func:`planned_run_dir`), or for a run no plan has (trained alone) the one the
training driver chooses for them (``armrepro.runs.identity.run_dir_for``, variant included). A typed
path in that spelling is resolved to the layout's (``armrepro.runs.layout.resolve_run_path``). A run that is not there is an error naming the
nearest existing runs. ``--profile`` and ``--backend`` default to params.yaml's ``profile`` and
``backend``; without a params.yaml, ``--backend`` is training's default (``armrepro.cli.primary``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from armrepro.publish import tables
from armrepro.runs import layout
from armrepro.stages.defaults import StageParser, profile_names

FIELDS = ("algo", "her", "strength", "seed")
N_NEAREST = 5


class RunParser(StageParser):
    """The parser of :func:`run_parser`: a run's fields and ``--override`` are checked as training's overrides."""

    def training_overrides(self, ns: argparse.Namespace) -> list[str] | None:
        """All four fields given: the overrides that train the run (a bad one exits 1 with did-you-mean)."""
        if any(getattr(ns, f, None) is None for f in FIELDS) or getattr(ns, "run_dir", None) is not None:
            return None
        fields = [f"{f}={getattr(ns, f)}" for f in FIELDS]
        return [*([f"profile={ns.profile}"] if ns.profile else []), f"backend={ns.backend}", *fields,
                *ns.override]


class RunNotFoundError(ValueError):
    """The run a command line names does not exist (the message lists the nearest runs that do)."""


def run_parser(prog: str, description: str, argv: list[str] | None = None) -> RunParser:
    """Argument parser with ``RUN_DIR`` or the run's fields (defaults of profile and backend: params.yaml)."""
    from armrepro.cli.primary import default_backend
    from armrepro.config import Backend

    ap = RunParser(prog, description, ("profile",), argv)
    ap.add_argument("run_dir", type=Path, nargs="?", default=None, metavar="RUN_DIR",
                    help="a finished training run (holds model.zip); her=true/strength=1 spellings are accepted. "
                         "Or name the run by its fields:")
    g = ap.add_argument_group("a run by its fields (instead of RUN_DIR), spelled as training overrides")
    g.add_argument("--algo", help="algorithm (ddpg|td3)")
    g.add_argument("--her", help="HER on or off (true|false)")
    g.add_argument("--strength", help="muscle strength the run was trained at (1, 0.5)")
    g.add_argument("--seed", help="seed of the run (0, 1, ...)")
    profile = ap.param_defaults.get("profile")
    g.add_argument("--profile", default=profile,
                   help=f"training profile of the run ({'|'.join(profile_names())})"
                        + (f" {ap.from_params('profile')}" if profile is not None else ""))
    backend = ap.top_level("backend")
    g.add_argument("--backend", choices=[b.value for b in Backend], default=backend or default_backend(),
                   help="training backend of the run" + (f" {ap.from_params('backend')}" if backend is not None
                                                         else " (default: %(default)s, as training's)"))
    g.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="a training override the run was trained with (e.g. env.target_radius=0.05): its "
                        "variant directory; repeatable")
    g.add_argument("--outputs", type=Path, default=tables.OUTPUTS, help="outputs root")
    return ap


def run_from_args(a: argparse.Namespace) -> Path:
    """The run directory the parsed arguments name; ValueError (or :class:`RunNotFoundError`) if none."""
    given = [f for f in FIELDS if getattr(a, f) is not None]
    if a.run_dir is not None:
        if given:
            raise ValueError(f"name the run by RUN_DIR or by its fields, not both (got RUN_DIR and "
                             f"{', '.join('--' + f for f in given)})")
        return find_run_path(a.run_dir, a.backend, a.outputs)
    if not given:
        raise ValueError("name a run: RUN_DIR, or --algo, --her, --strength and --seed (see --help)")
    absent = [f"--{f}" for f in FIELDS if f not in given]
    if absent:
        raise ValueError(f"a run by its fields needs --algo, --her, --strength and --seed: {', '.join(absent)} "
                         "missing")
    if a.profile is None:
        raise ValueError("a run by its fields needs --profile (no params.yaml here to default it)")
    return find_run(a.profile, a.backend, a.algo, a.her, a.strength, a.seed, a.override, a.outputs)


def find_run(profile: str, backend: str, algo: str, her: str, strength: str, seed: str,
             overrides: list[str] | None = None, outputs: str | Path = tables.OUTPUTS) -> Path:
    """The existing directory of the run with these fields under ``outputs/runs``; RunNotFoundError if absent.

    The fields and ``overrides`` are spelled as training overrides; ValueError names a value
    training would reject.
    """
    from hydra.errors import HydraException

    from armrepro.runs.identity import run_dir_for
    from armrepro.stages.common import runs_root

    planned = planned_run_dir(profile, backend, algo, her, strength, seed, list(overrides or []), outputs)
    if planned is not None and planned.is_dir():
        return planned
    try:  # a run of no plan (trained alone) or not there: the directory training composes for it
        path = run_dir_for(profile, backend, algo, her, strength, seed, list(overrides or []),
                           out_root=runs_root(outputs, profile))
    except HydraException as err:
        from armrepro.cli.overrides import override_problem

        ovs = [f"profile={profile}", f"backend={backend}", f"algo={algo}", f"her={her}", f"strength={strength}",
               f"seed={seed}", *(overrides or [])]
        raise ValueError(f"not a run training could make: {override_problem(ovs) or _short(err)}") from None
    if not path.is_dir():
        train = " ".join(["python -m armrepro", f"profile={profile}", f"backend={backend}", f"algo={algo}",
                          f"her={her}", f"strength={strength}", f"seed={seed}", *(overrides or [])])
        raise RunNotFoundError(_not_found(path, Path(outputs) / tables.RUNS_ROOT.name, train))
    return path


def planned_run_dir(profile: str, backend: str, algo: str, her: str, strength: str, seed: str,
                    overrides: list[str], outputs: str | Path = tables.OUTPUTS) -> Path | None:
    """The directory the study plan of ``overrides`` (``armrepro.study``: its sweep's plan.json) gives the run
    with these fields; None when there is no such plan (or it is out of date) or the run is not in it."""
    from armrepro.stages.common import runs_root
    from armrepro.study.expand import study_overrides
    from armrepro.study.spec import PlanError
    from armrepro.study.store import load_plan

    try:
        key = (str(algo), {"true": True, "false": False}[str(her).lower()], float(strength), int(seed))
        plan = load_plan(runs_root(outputs, profile), profile, backend, study_overrides(overrides))
    except (KeyError, ValueError, PlanError):  # PlanError: a ValueError too
        return None
    spec = plan.find(*key)
    return None if spec is None else spec.run_dir


def find_run_path(path: str | Path, backend: str | None = None, outputs: str | Path = tables.OUTPUTS) -> Path:
    """The existing run directory a typed path means (:func:`armrepro.runs.layout.resolve_run_path`)."""
    found = layout.resolve_run_path(path, backend)
    if found.is_dir():
        return found
    if layout.parse_user_relpath(found) is None:
        field = str(path).partition("=")[0]
        if "/" not in str(path) and field in FIELDS:  # `export strength=1`: a field typed as a training override
            raise RunNotFoundError(f"{path}: no such run directory (a run by its fields: --algo, --her, --strength "
                                   f"and --seed, e.g. --{field} {str(path).partition('=')[2]})")
        raise RunNotFoundError(f"{path}: no such run directory")
    raise RunNotFoundError(_not_found(found, layout.runs_tree_of(found) or Path(outputs) / tables.RUNS_ROOT.name))


def _not_found(path: Path, tree: Path,
               train: str = "python -m armrepro profile=... algo=... her=... strength=... seed=...") -> str:
    """``<path>: no such run directory`` and the nearest runs under ``tree`` (or that there are none)."""
    near = layout.nearest_runs(tree, path, N_NEAREST)
    if not near:
        return f"{path}: no such run directory, and no runs at all under {tree}. Train it first ({train})."
    return f"{path}: no such run directory; the nearest runs there are: " + ", ".join(p.as_posix() for p in near)


def _short(err: Exception) -> str:
    """Hydra's message without its config search path listing, on one line."""
    text = str(err).split("Config search path")[0]
    return " ".join(text.split())
