"""What every pipeline stage shares: arguments, table locations under an outputs root, the study's plan, the
check that its runs are all there, metadata files, and a process pool over runs."""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass, field
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, TypeVar

import pandas as pd

from armrepro.config import Backend
from armrepro.publish import tables
from armrepro.stages.defaults import StageParser, profile_names
from armrepro.runs.layout import RunKey
from armrepro.stages.grid import GridStatus, split_finished
from armrepro.study.spec import PlanError, RunSpec, StudyPlan

BACKENDS = tuple(b.value for b in Backend)

T = TypeVar("T")
R = TypeVar("R")


class _ReadingAction(argparse.Action):
    """``--reading NAME`` (repeatable): one ``reading=[a,b,...]`` override among the ``--override`` list."""

    def __call__(self, parser: argparse.ArgumentParser, ns: argparse.Namespace, value: Any,
                 option: str | None = None) -> None:
        overrides = list(getattr(ns, "override", None) or [])
        names: list[str] = []
        for o in overrides:
            if o.startswith("reading=["):
                names = [n for n in o[len("reading=["):-1].split(",") if n]
        overrides = [o for o in overrides if not o.startswith("reading=[")]
        names = [*names, str(value)]
        from armrepro.config import ConfigError
        from armrepro.validation.readings import check_selection

        try:  # readings that set a key to different values, or one named twice: one argparse error
            check_selection(names)
        except ConfigError as err:
            parser.error(str(err))
        ns.override = [*overrides, f"reading=[{','.join(names)}]"]


def add_study_args(ap: StageParser, backend_flag: str = "--backend") -> None:
    """The options that name a study: profile, outputs root, backend and variant overrides."""
    ap.add_param("--profile", help=f"profile whose sweep grid is reported ({'|'.join(profile_names())})")
    ap.add_argument("--outputs", default=str(tables.OUTPUTS), help="outputs root")
    backend = ap.top_level("backend")
    ap.add_argument(backend_flag, dest="study_backend", choices=BACKENDS,
                    **({"default": backend} if backend is not None else {"required": True}),
                    help="training backend of the study's runs (their directory level)"
                         + (f" {ap.from_params('backend')}" if backend is not None else ""))
    ap.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                    help="a training override of the study's runs (e.g. env.target_radius=0.05): the "
                         "stage reads that variant's runs and writes that variant's tables; repeatable")
    ap.add_argument("--reading", action=_ReadingAction, metavar="NAME",
                    help="a reading of the paper's open points (conf/reading/NAME.yaml, docs/fidelity.md): the "
                         "study of runs trained with reading=[NAME,...]; repeatable, combined")


def add_study_dir_arg(ap: argparse.ArgumentParser) -> None:
    """``--study DIR``: the study root itself, for stages that read only tables (coactivation, report)."""
    ap.add_argument("--study", default=None,
                    help="the study directory itself (default: outputs/<profile>/<backend>[/<variant>])")


def parser(prog: str, description: str, sources: Sequence[str], argv: Sequence[str] | None = None,
           backend_flag: str = "--backend") -> StageParser:
    """Argument parser with the options every stage over runs takes (defaults: ``sources`` of params.yaml)."""
    ap = StageParser(prog, description, ("profile", *sources), argv)
    add_study_args(ap, backend_flag)
    ap.add_param("--allow-partial", action="store_true",
                 help="go on when runs are missing (the report then says so at its top)")
    ap.add_param("--jobs", type=int, help="worker processes")
    ap.add_param("--keep-stale", action="store_true",
                 help="accept runs trained by other code (stale); the report then labels them at its top")
    add_allow_bad_inputs(ap)
    return ap


def add_allow_bad_inputs(ap: StageParser) -> None:
    """``--allow-bad-inputs`` (``pipeline.allow-bad-inputs``): skip runs whose inputs are unreadable."""
    ap.add_param("--allow-bad-inputs", action="store_true",
                 help="skip a run whose input (learning curve, model.zip, MCAP log) is unreadable or "
                      "breaks its schema instead of stopping; meta.json counts it and the report lists it")


def log_stage_parser(name: str, doc: str, argv: Sequence[str] | None) -> StageParser:
    """The parser of a stage that reads the evaluate stage's tables and logs (defaults: params.yaml's
    ``profile``, ``pipeline`` and ``<name>`` sections): the study options, ``--study`` and ``--allow-bad-inputs``."""
    ap = StageParser(f"python -m armrepro.stages.{name}", doc.split("\n\n")[0], ("profile", "pipeline", name), argv)
    add_study_args(ap)
    add_study_dir_arg(ap)
    add_allow_bad_inputs(ap)
    return ap


def study_of(a: argparse.Namespace, stage: str) -> Path:
    """The study root named by :func:`add_study_args` options (``outputs/<profile>/<backend>[/<variant>]``);
    with overrides, the variant is the study plan's (:func:`study_plan`)."""
    if getattr(a, "study", None):
        return Path(a.study)
    if not a.override:
        return study_root(a.outputs, a.profile, a.study_backend)
    plan = study_plan(a.outputs, a.profile, a.study_backend, list(a.override), stage)
    return study_root(a.outputs, a.profile, a.study_backend, plan.variant)


def study_root(outputs: str | Path, profile: str, backend: str = "sb3", variant: str | None = None) -> Path:
    """Where the stage tables of a study live: ``outputs/<profile>/<backend>[/<variant>]``."""
    root = Path(outputs) / profile / backend
    return root / variant if variant else root


def study_plan(outputs: str | Path, profile: str, backend: str, overrides: Sequence[str], stage: str,
               out_root: str | Path | None = None) -> StudyPlan:
    """The plan of the study of ``overrides`` whose runs are under ``out_root`` (default: the profile's under the
    outputs root, :func:`runs_root`), read by ``armrepro.study.store``; or exit 1 with one line naming the file
    and the command that writes it."""
    from armrepro.study.expand import study_overrides
    from armrepro.study.store import load_plan

    root = runs_root(outputs, profile) if out_root is None else Path(out_root)
    try:
        return load_plan(root, profile, backend, study_overrides(overrides))
    except PlanError as err:
        sys.exit(f"{stage}: {err}; {plan_hint(root, profile, backend, overrides)}")


def plan_hint(out_root: Path, profile: str, backend: str, overrides: Sequence[str]) -> str:
    """What writes a study's plan: its training sweep (or dvc repro), or ``--write-plan`` without training."""
    from armrepro.cli.overrides import path_override

    where = [] if out_root == runs_root(tables.OUTPUTS, profile) else [path_override("out_root", out_root)]
    args = " ".join([f"profile={profile}", f"backend={backend}", *where, *overrides])
    return (f"write it with python -m armrepro --write-plan -m {args} (or train the study: the same command "
            "without --write-plan, or dvc repro)")


def run_keys(frame: pd.DataFrame, plan: StudyPlan | None, table: str | Path, stage: str) -> list[RunKey]:
    """The run of each row of a stage table: the plan's (exit 1 naming the table when a row's run is not in it),
    or, for a study named by its tables alone (``--study``: no plan), the row's own coordinates."""
    keys = []
    for row in frame[["algo", "her", "strength", "seed"]].itertuples(index=False):
        if plan is None:
            keys.append(RunKey(str(row.algo), bool(row.her), float(row.strength), int(row.seed)))
            continue
        spec = plan.find(row.algo, row.her, row.strength, row.seed)
        if spec is None:
            sys.exit(f"{stage}: {table} lists run algo={row.algo}/her={row.her}/strength={row.strength}/"
                     f"seed={row.seed}, which the study's plan does not have: the table is of another study; "
                     "rerun the evaluate stage")
        keys.append(spec.key)
    return keys


def at(path: Path, outputs: str | Path) -> Path:
    """A ``tables`` path relocated under another outputs root."""
    return Path(outputs) / Path(path).relative_to(tables.OUTPUTS)


def inside(out: Path, path: Path, stage_dir: Path) -> Path:
    """A ``tables`` path under the stage directory ``stage_dir``, relocated into ``out`` (being written)."""
    return Path(out) / Path(path).relative_to(stage_dir)


def runs_root(outputs: str | Path, profile: str) -> Path:
    """Where the runs of ``profile`` live (``out_root`` of ``conf/config.yaml``: one root per profile)."""
    return at(tables.RUNS_ROOT, outputs) / profile


def grid_overrides(outputs: str | Path, profile: str, backend: str, overrides: list[str]) -> list[str]:
    """The training overrides that describe a study's runs under an outputs root."""
    from armrepro.cli.overrides import path_override

    # quoted: a path may hold ',', '=', quotes or non-ASCII characters, which Hydra's grammar would parse
    return [f"backend={backend}", path_override("out_root", runs_root(outputs, profile)), *overrides]


def select_runs(profile: str, outputs: str | Path, allow_partial: bool, stage: str, backend: str = "sb3",
                overrides: list[str] | None = None, keep_stale: bool = False,
                allow_bad_inputs: bool = False) -> "Selection":
    """The runs a stage uses: the finished runs of the study's plan (stale ones only with ``keep_stale``).

    The plan is the study's ``plan.json`` (:func:`study_plan`; missing, out of date or of another study:
    exit 1 with one line naming the command that writes it).

    Exits naming the runs when some are being trained now (their directories are locked; with
    ``allow_partial`` they are left out), missing (unless ``allow_partial``) or stale (unless
    ``keep_stale``), and with one line when the study's runs directory does not exist at all. A run
    whose done.json is damaged or foreign is one line naming the file: the stage exits, unless
    ``allow_bad_inputs`` (skipped, said on one line, counted in :attr:`Selection.bad_inputs`) or
    ``allow_partial`` (left out as missing).
    """
    root = runs_root(outputs, profile) / backend
    _need_runs_dir(stage, profile, backend, root)  # before the plan: there is none without this directory
    plan = study_plan(outputs, profile, backend, list(overrides or []), stage)
    grid = list(plan.runs)
    root = grid[0].run_dir.parents[3] if grid else root
    _need_runs_dir(stage, profile, backend, root)
    st = split_finished(grid)
    bad_inputs = skip_bad_done(stage, st, allow_partial, allow_bad_inputs)
    locked = [f"{r.key.relpath}: {why}" for r, why in st.locked]
    missing = [f"{r.key.relpath}: {why}" for r, why in st.missing]
    stale = [f"{r.key.relpath}: {why}" for r, why in st.stale]
    head = f"{stage}: <n> of {len(grid)} runs of profile '{profile}' under {root}"
    _refuse_or_go_on(head + " are being trained now (a process holds their run lock)", locked, allow_partial,
                     "Wait for that training to end (or stop it), then rerun this stage; --allow-partial leaves "
                     "them out.", "--allow-partial: continuing without them")
    missing += locked
    _refuse_or_go_on(head + " are stale (the code changed since they were trained)", stale, keep_stale,
                     f"Retrain them (python -m armrepro -m profile={profile}, or dvc repro) or pass --keep-stale "
                     "(pipeline.keep-stale) to use them, labelled stale.", "--keep-stale: using them, labelled stale")
    _refuse_or_go_on(head + " are missing or unfinished", missing, allow_partial,
                     f"Train them (python -m armrepro -m profile={profile}) or pass --allow-partial for a report "
                     "that says it is partial.", "--allow-partial: continuing without them")
    used = st.finished + ([r for r, _ in st.stale] if keep_stale else [])
    used.sort(key=lambda r: (r.key.algo, r.key.her, r.key.strength, r.key.seed))
    if not used:
        sys.exit(f"{stage}: no finished run of profile '{profile}' under {root}")
    return Selection(used, missing, stale if keep_stale else [], plan, bad_inputs)


def _need_runs_dir(stage: str, profile: str, backend: str, root: Path) -> None:
    """Exit with one line when the runs directory ``root`` does not exist."""
    if not root.is_dir():
        sys.exit(f"{stage}: no runs of profile '{profile}' (backend {backend}) under {root}: that directory does "
                 f"not exist; train them first (python -m armrepro -m profile={profile} backend={backend}, or "
                 "dvc repro), or pass --outputs for another outputs root")


def skip_bad_done(stage: str, st: GridStatus, allow_partial: bool, allow_bad_inputs: bool) -> list[dict[str, str]]:
    """The runs of ``st`` whose done.json is damaged or foreign (``st.bad_done``), dealt with as bad inputs.

    Without ``allow_bad_inputs`` or ``allow_partial`` the stage exits with one line naming the (first)
    file. With ``allow_bad_inputs`` they are taken out of ``st.missing``, each said on one stderr line,
    and returned as ``bad_inputs`` entries (``BadInput.as_dict``) for the stage's meta.json; with
    ``allow_partial`` alone they stay missing runs (returns []).
    """
    if st.bad_done and not (allow_partial or allow_bad_inputs):
        more = f" (and {len(st.bad_done) - 1} more run(s) like it)" if len(st.bad_done) > 1 else ""
        sys.exit(f"{stage}: {st.bad_done[0][1]}{more}; retrain the run, or pass --allow-bad-inputs to skip it "
                 "(--allow-partial: count it missing)")
    if not (st.bad_done and allow_bad_inputs):
        return []
    from armrepro.runs.layout import DONE_FILE
    from armrepro.stages.inputs import BadInput

    bad_dirs = {r.run_dir for r, _ in st.bad_done}
    st.missing = [(r, why) for r, why in st.missing if r.run_dir not in bad_dirs]
    out = []
    for r, why in st.bad_done:
        path = (r.run_dir / DONE_FILE).as_posix()
        out.append(BadInput(r.key.relpath, path, why.removeprefix(f"{path}: ")).as_dict())
        print(f"{stage}: skipping {why} (--allow-bad-inputs)", file=sys.stderr)
    return out


def _refuse_or_go_on(head: str, lines: list[str], allowed: bool, hint: str, going_on: str) -> None:
    """Exit listing ``lines`` (with ``hint``) unless ``allowed``; then only warn. Nothing when empty."""
    if not lines:
        return
    msg = head.replace("<n>", str(len(lines)), 1) + ":\n  " + "\n  ".join(lines[:50]) + ("\n  ..." if len(lines) > 50 else "")
    if not allowed:
        sys.exit(msg + "\n" + hint)
    print(f"{msg}\n({going_on})", file=sys.stderr)


@dataclass
class Selection:
    """The runs a stage uses, what it left out (missing) or accepted (stale), and the study's plan."""

    runs: list[RunSpec]
    missing: list[str]
    stale: list[str]
    plan: StudyPlan  # the study's plan the runs were selected from
    #: runs skipped for a damaged done.json under --allow-bad-inputs (``BadInput.as_dict`` entries)
    bad_inputs: list[dict[str, str]] = field(default_factory=list)

    @property
    def variant(self) -> str | None:
        """The study's variant (its plan's): where its tables live."""
        return self.plan.variant

    def study(self, outputs: str | Path, profile: str, backend: str) -> Path:
        """The study root of these runs (see :func:`study_root`)."""
        return study_root(outputs, profile, backend, self.variant)


def run_frame(rows: list[dict[str, Any]], columns: list[str]) -> pd.DataFrame:
    """DataFrame with exactly ``columns``, in order (missing columns are an error)."""
    df = pd.DataFrame(rows)
    absent = [c for c in columns if c not in df.columns]
    if rows and absent:
        raise KeyError(f"rows lack columns {absent}")
    return df.reindex(columns=columns)


def key_columns(run: RunSpec) -> dict[str, Any]:
    """The run-coordinate columns of every table."""
    k = run.key
    return {"algo": k.algo, "her": k.her, "strength": k.strength, "seed": k.seed, "condition": k.condition}


def write_csv(df: pd.DataFrame, path: Path) -> None:
    """Write a table atomically with a fixed float format (stable bytes across reruns)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    df.to_csv(tmp, index=False, float_format="%.10g")
    os.replace(tmp, path)


def write_meta(path: Path, meta: dict[str, Any]) -> None:
    """Write a stage's metadata JSON atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2, sort_keys=True, default=str))
    os.replace(tmp, path)


#: seconds between a pool worker's checks that the stage process that started it is still alive
PARENT_POLL_S = 1.0


def _exit_with_parent(parent_pid: int, poll_s: float) -> None:
    """Pool-worker initializer: end this worker as soon as ``parent_pid`` (the stage) has ended.

    A worker outlives a stage killed by a signal (SIGTERM, SIGKILL, the end of a session) and would
    go on with the tasks already queued to it, writing runs nobody waits for while a restarted stage
    trains the same ones. The runs resume from their checkpoints, so ending the worker loses only
    the steps since the last one.
    """
    import threading

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(3)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def map_runs(fn: Callable[[T], R], items: Iterable[T], jobs: int, desc: str) -> list[R]:
    """``[fn(x) for x in items]`` over ``jobs`` processes, in order, with a progress bar on a TTY."""
    from tqdm import tqdm

    items = list(items)
    bar = tqdm(total=len(items), desc=desc, unit="run", disable=not sys.stderr.isatty())
    out: list[R] = []
    try:
        if jobs <= 1 or len(items) <= 1:
            for x in items:
                out.append(fn(x))
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=jobs, initializer=_exit_with_parent,
                                     initargs=(os.getpid(), PARENT_POLL_S)) as pool:
                for r in pool.map(fn, items):
                    out.append(r)
                    bar.update(1)
    finally:
        bar.close()
    return out


def spawn_map(fn: Callable[[T], R], items: Iterable[T], jobs: int, name: str,
              describe: Callable[[R], str] = lambda _: "done") -> list[R]:
    """``[fn(x) for x in items]`` in ``jobs`` spawned processes (fresh interpreters, no torch or RNG state
    shared), submitted in order, results in order; one stderr line per finished item (for long trainings)."""
    items = list(items)
    timer = Timer()
    out: list[Any] = [None] * len(items)

    def say(n: int, r: R) -> None:
        print(f"{name}: [{n}/{len(items)}] {describe(r)} ({timer.seconds / 60:.1f} min)", file=sys.stderr)

    if jobs <= 1 or len(items) <= 1:
        for i, x in enumerate(items):
            out[i] = fn(x)
            say(i + 1, out[i])
        return out
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"), initializer=_exit_with_parent,
                             initargs=(os.getpid(), PARENT_POLL_S)) as pool:
        futures = {pool.submit(fn, x): i for i, x in enumerate(items)}
        for n, f in enumerate(as_completed(futures), 1):
            out[futures[f]] = f.result()
            say(n, out[futures[f]])
    return out


class Timer:
    """Wall-clock seconds since construction."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    @property
    def seconds(self) -> float:
        """Elapsed wall time [s]."""
        return time.perf_counter() - self.t0
