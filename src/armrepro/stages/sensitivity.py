"""Stage ``sensitivity``: every reading of the paper's open points trained and evaluated beside a baseline of the same budget.

    python -m armrepro.stages.sensitivity [--n-seeds 8] [--strengths 1.0] [--readings a b ...]
        [--more a=16@0.5,1.0 ...] [--alone a=16@0.5,1.0 ...] [--combination a b]
    # defaults: params.yaml

A *reading* (``conf/reading/``, docs/fidelity.md) is one way to read a sentence the paper leaves
open. For the baseline and for each reading this stage trains ``--n-seeds`` seeds (0 ..
n-1) of the four conditions at each of ``--strengths``, with the profile's budget, and evaluates
them with the main study's own stages (evaluate, shrink-target, robustness, coactivation, behaviour), so every number is
computed by the same code as the main study's. ``--n-seeds 0`` turns the stage off (the quick
default): it then writes only an index saying so.

Runs live under ``<sensitivity-root>/runs/<profile>/<backend>/[reading=<r>/]...`` and each study's
tables under ``<sensitivity-root>/<profile>/<backend>/[reading=<r>/]{eval,robustness,coactivation,behaviour}``.
A reading that changes nothing for a condition (``shared-hparams`` for TD3) uses the baseline's
runs of that condition (the run directory is named by the readings that change the run), so it
is trained once. A reading ``a+b`` is one study of both readings together on the same budget (e.g.
``relabel-penalty+shared-hparams``); its runs of a condition that only one of them changes are that
reading's own. Training is one queue over ``--jobs`` processes, costliest condition first;
finished runs are skipped and crashed ones resume (the run driver's checkpoints), so the stage
can be stopped and rerun. A run the main study has already trained (under ``--main-outputs``,
with the same config hash and code fingerprint: the baseline's seeds are the main study's seeds
0 .. n-1) is copied instead of trained again (:func:`adopt_runs`): a seed's result does not depend
on the seeds trained beside it (tests/test_batched.py::test_seed_independent_of_batch).
Each study's plan (``armrepro.study``: its runs, ``plans/<digest>.json`` under the runs' root) is written
before anything is trained, and the evaluation stages read it. ``index.json`` (last) lists the studies,
their tables and the cost.

``--alone a=16@0.5,1.0`` trains reading ``a`` on that budget with no baseline beside it: the report judges
every reading against the main study's runs of the same seeds, so a reading's cells can be filled in (the
paper-literal factorial's, :mod:`armrepro.report.factorial`) without training the baseline again.

``--combination a b`` adds one more study: the readings a and b together on the profile's whole
grid (every seed and strength: 256 runs on the paper profile), the candidate for a new default,
to be read beside the main study (the report's "Why our numbers differ").
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from armrepro.stages.common import Timer, grid_overrides, runs_root, spawn_map, study_root, write_meta
from armrepro.stages.defaults import StageParser, group_names
from armrepro.stages.grid import split_finished
from armrepro.study.spec import RunSpec, StudyPlan

INDEX_FILE = "index.json"
REQUEST_FILE = "request.json"  # in the runs' root: what the stage was last asked for
BASELINE = "baseline"
COMBINATION_PREFIX = "combination "  # the name of the combination study: "combination a+b"


@dataclass(frozen=True)
class Study:
    """One column of the sensitivity table: the baseline or one reading, as stage overrides."""

    name: str
    overrides: tuple[str, ...]

    def stage_args(self) -> list[str]:
        """The ``--override`` flags that select this study's runs in the evaluation stages."""
        return [x for o in self.overrides for x in ("--override", o)]


Budget = tuple[int, tuple[float, ...]]  # (seeds, strengths) of one study


def parse_more(items: Sequence[str]) -> dict[str, Budget]:
    """``["joint-damping=16@0.5,1.0", "action-noise=16"]`` -> {reading: (seeds, strengths or ())}."""
    out: dict[str, Budget] = {}
    for item in items:
        if not isinstance(item, str):
            raise ValueError(f"bad budget {item!r} in {list(items)!r}: a YAML flow list splits READING=SEEDS@S1,S2 "
                             "at its comma; quote the entry (more: [\"joint-damping=16@0.5,1.0\"]) or write one "
                             "entry per line (- joint-damping=16@0.5,1.0)")
        name, sep, rest = item.partition("=")
        seeds, _, strengths = rest.partition("@")
        try:
            n = int(seeds)
            ss = tuple(float(x) for x in strengths.split(",")) if strengths else ()
        except ValueError:
            n, ss = -1, ()
        if not sep or not name or n < 1 or any(not 0 < x <= 1 for x in ss):
            raise ValueError(f"bad budget {item!r}: expected READING=SEEDS or READING=SEEDS@S1,S2 "
                             "(seeds >= 1, strengths in (0, 1]), e.g. joint-damping=16@0.5,1.0")
        out[name] = (n, ss)
    return out


def _grid(n_seeds: int, strengths: Sequence[float]) -> tuple[str, str]:
    return (f"seed=range(0,{int(n_seeds)})", "strength=" + ",".join(repr(float(s)) for s in strengths))


def studies(readings: Sequence[str], n_seeds: int, strengths: Sequence[float],
            more: dict[str, Budget] | None = None) -> list[Study]:
    """The baseline and one study per reading, each over seeds 0 .. n_seeds-1 at ``strengths``.

    ``more`` gives a reading a larger budget (more seeds, other strengths: the issue's "16 seeds where
    a reading moves a Table I cell, and 50 % force where the effect could depend on strength"); the
    baseline then covers every budget (the most seeds, every strength), so each reading has its
    comparison.
    """
    if n_seeds < 1:
        raise ValueError(f"n_seeds must be >= 1, got {n_seeds}")
    if not strengths:
        raise ValueError("need at least one strength")
    names = [r for r in readings if r != BASELINE]
    if len(set(names)) != len(names):
        raise ValueError(f"a reading is listed twice: {list(readings)}")
    more = dict(more or {})
    unknown = sorted(set(more) - set(names))
    if unknown:
        raise ValueError(f"a budget is given for readings not studied: {unknown}")
    budgets = {r: (max(n_seeds, more[r][0]), more[r][1] or tuple(strengths)) if r in more
               else (n_seeds, tuple(strengths)) for r in names}
    base_seeds = max([n_seeds, *(b[0] for b in budgets.values())])
    base_strengths = list(dict.fromkeys(float(x) for b in [(0, tuple(strengths)), *budgets.values()] for x in b[1]))
    return [Study(BASELINE, _grid(base_seeds, base_strengths))] + [
        Study(r, (*_grid(*budgets[r]), f"reading=[{','.join(reading_parts(r))}]")) for r in names]


def alone_studies(alone: dict[str, Budget], strengths: Sequence[float]) -> list[Study]:
    """Readings trained on their own budget with no baseline of their own (``--alone``; strengths default to
    ``strengths``): each is judged against the main study's runs of the same seeds, as every reading is in the
    report (armrepro.report.effects), e.g. the cells of the paper-literal factorial (armrepro.report.factorial)."""
    if not strengths and any(not ss for _, ss in alone.values()):
        raise ValueError("need at least one strength")
    return [Study(r, (*_grid(n, ss or tuple(strengths)), f"reading=[{','.join(reading_parts(r))}]"))
            for r, (n, ss) in alone.items() if r != BASELINE]


def reading_parts(name: str) -> list[str]:
    """The readings of one study: ``"relabel-penalty+shared-hparams"`` -> both (readings studied together)."""
    parts = [p.strip() for p in name.split("+")]
    if any(not p for p in parts) or len(set(parts)) != len(parts):
        raise ValueError(f"bad reading {name!r}: expected NAME or NAME+NAME (each once), e.g. "
                         "relabel-penalty+shared-hparams")
    return parts


def combination_study(readings: Sequence[str]) -> Study | None:
    """The readings together on the profile's whole grid (no seed or strength restriction); None if empty."""
    names = sorted(dict.fromkeys(r for r in readings if r != BASELINE))
    if not names:
        return None
    return Study(COMBINATION_PREFIX + "+".join(names), (f"reading=[{','.join(names)}]",))


def study_plans(root: str | Path, profile: str, backend: str, plan: Sequence[Study]) -> dict[Study, StudyPlan]:
    """The plan of every study (``armrepro.study.expand.build_plan``: its runs under ``root``), in order."""
    from armrepro.study.expand import build_plan

    return {st: build_plan(profile, grid_overrides(root, profile, backend, list(st.overrides))) for st in plan}


def training_queue(plans: Sequence[StudyPlan]) -> list[list[RunSpec]]:
    """The unfinished runs of every study's plan, one group per condition directory, costliest group first.

    A run shared by several studies (a reading inactive for its condition) appears once.
    """
    by_dir: dict[Path, RunSpec] = {}
    for p in plans:
        for r in p.runs:
            by_dir.setdefault(r.run_dir, r)
    status = split_finished(list(by_dir.values()))
    # a locked run is being trained by another process: queued, the driver's lock then skips it, saying so
    todo = [r for r, _ in status.missing] + [r for r, _ in status.stale] + [r for r, _ in status.locked]
    groups: dict[Path, list[RunSpec]] = {}
    for r in todo:
        # the seeds of one condition train together (batched) when they share everything but the seed
        groups.setdefault(r.run_dir.parent, []).append(r)
    out = [sorted(g, key=lambda r: r.key.seed) for g in groups.values()]
    return sorted(out, key=lambda g: (-g[0].cost * len(g), str(g[0].run_dir)))


def adopt_runs(runs: Sequence[RunSpec], root: str | Path, main_root: str | Path, profile: str) -> list[RunSpec]:
    """Copy into ``root`` the runs of ``runs`` the main study under ``main_root`` has already trained; returns them.

    A run is adopted when it is not finished under ``root`` and the main study's run at the same
    path below the runs root (``runs/<profile>/<backend>/...``) is finished with the same config
    hash and this code's fingerprint, the check the run driver itself makes before it skips a run.
    The copy is written beside its place and renamed into it, so a crash leaves no half-copied run.
    """
    import dataclasses
    import shutil

    src_base, dst_base = runs_root(main_root, profile), runs_root(root, profile)
    if src_base.resolve() == dst_base.resolve() or not src_base.is_dir():
        return []
    status = split_finished(list(runs))
    # each unfinished run and the same run where the main study keeps it
    todo = [(r, src_base / r.run_dir.relative_to(dst_base)) for r, _ in [*status.missing, *status.stale]]
    # finished there by the run driver's own test
    there = split_finished([dataclasses.replace(r, run_dir=src) for r, src in todo])
    done_there = {m.run_dir for m in there.finished}
    adopted = []
    for r, src in todo:
        if src not in done_there:
            continue
        tmp = r.run_dir.with_name(r.run_dir.name + ".adopting")
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(src, tmp)
        if r.run_dir.exists():
            shutil.rmtree(r.run_dir)  # an unfinished or stale run of its own: the main study's finished one replaces it
        tmp.rename(r.run_dir)
        adopted.append(r)
    return adopted


def train_group(runs: Sequence[RunSpec]) -> str:
    """Train (or resume) the runs of one condition with the run driver, under their run locks
    (``armrepro.runs.locked``: a run another process holds is skipped); returns the condition's directory."""
    from armrepro.runs.locked import train_locked

    train_locked([r.config for r in runs], [r.run_dir for r in runs])
    return str(runs[0].run_dir.parent)


def train_queue(queue: Sequence[Sequence[RunSpec]], jobs: int) -> None:
    """Train the groups of ``queue`` over ``jobs`` worker processes (spawned: no state shared), in order."""
    if not queue:
        return
    n_runs = sum(len(g) for g in queue)
    print(f"sensitivity: training {n_runs} runs in {len(queue)} conditions, {jobs} at a time", file=sys.stderr)
    spawn_map(train_group, [list(g) for g in queue], jobs, "sensitivity", str)


def evaluate_study(st: Study, common: list[str], jobs: int) -> None:
    """Run the main study's evaluation stages on one study: evaluate, shrink-target, robustness, coactivation,
    behaviour (their defaults: params.yaml), so that every claim of the report can be checked per reading."""
    from armrepro.stages import behaviour, coactivation, evaluate, robustness, shrink_target

    evaluate.main([*common, "--jobs", str(jobs), *st.stage_args()])
    shrink_target.main([*common, "--jobs", str(jobs), *st.stage_args()])
    robustness.main([*common, "--jobs", str(jobs), *st.stage_args()])
    coactivation.main([*common, *st.stage_args()])  # these two take no --jobs: one process each
    behaviour.main([*common, *st.stage_args()])


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = StageParser("python -m armrepro.stages.sensitivity", __doc__.split("\n\n")[0],
                     ("profile", "backend", "workers", "sensitivity"), argv)
    ap.add_param("--profile", help="the training budget of every study (conf/profile/)")
    ap.add_param("--backend", choices=("batched", "sb3"), help="training backend")
    ap.add_param("--jobs", type=int, help="training and evaluation worker processes")
    ap.add_param("--n-seeds", type=int, help="seeds per condition and study; 0 = the stage is off")
    ap.add_param("--strengths", type=float, nargs="+", help="muscle strengths (fractions of F_max)")
    ap.add_param("--readings", nargs="+", help="readings of conf/reading/ to study beside the baseline")
    ap.add_param("--more", nargs="*", help="larger budgets for some readings: READING=SEEDS[@S1,S2] (the baseline "
                 "covers them all)")
    ap.add_param("--combination", nargs="*", help="readings trained together on the profile's whole grid (none: off)")
    ap.add_param("--alone", nargs="*", help="readings trained at READING=SEEDS[@S1,S2] with no baseline of their own "
                 "(judged against the main study's runs of the same seeds)")
    ap.add_param("--root", help="sensitivity outputs root (runs and tables below it)")
    ap.add_param("--main-outputs", help="the main study's outputs root: its finished runs of the same config and "
                 "code are copied instead of retrained")
    a = ap.parse_args(argv)
    if a.n_seeds < 0 or a.jobs < 1 or any(not 0 < s <= 1 for s in a.strengths):
        ap.error("--n-seeds must be >= 0, --jobs >= 1 and every strength in (0, 1]")
    try:
        alone = parse_more(a.alone)
    except ValueError as exc:
        ap.error(str(exc).replace("bad budget", "bad --alone budget"))
    if a.n_seeds and (both := sorted(set(alone) & set(a.readings))):
        ap.error(f"{', '.join(both)}: in both --readings and --alone (a reading is studied once per stage run)")
    _check_readings(ap, [*a.readings, *a.combination, *alone])
    _check_combined(ap, sorted(dict.fromkeys(r for r in a.combination if r != BASELINE)))  # one study, together
    try:
        more = parse_more(a.more)
        if a.n_seeds:
            studies(a.readings, a.n_seeds, a.strengths, more)
    except ValueError as exc:
        ap.error(str(exc))
    timer = Timer()
    index_path = study_root(a.root, a.profile, a.backend) / INDEX_FILE
    # the DVC output exists even when nothing is trained (n-seeds 0, the quick default)
    write_meta(runs_root(a.root, a.profile) / a.backend / REQUEST_FILE,
               {"n_seeds": a.n_seeds, "strengths": list(a.strengths), "readings": list(a.readings),
                "more": list(a.more), "combination": list(a.combination), "alone": list(a.alone)})
    combo = combination_study(a.combination)
    solo = alone_studies(alone, a.strengths)
    if a.n_seeds == 0 and combo is None and not solo:
        write_meta(index_path, {"profile": a.profile, "backend": a.backend, "n_seeds": 0, "studies": [],
                                "note": "sensitivity.n-seeds is 0: no sensitivity study (set it to 8 for one)"})
        print(f"sensitivity: off (n-seeds 0) -> {index_path}")
        return
    plan = (studies(a.readings, a.n_seeds, a.strengths, more) if a.n_seeds else []) + solo
    plans = study_plans(a.root, a.profile, a.backend, [*plan, *([combo] if combo else [])])
    where = {st: study_root(a.root, a.profile, a.backend, p.variant) for st, p in plans.items()}
    if combo is not None:
        # a one-reading combination has that reading's study directory: its whole grid supersedes the subset
        plan = [st for st in plan if where[st] != where[combo]] + [combo]
    from armrepro.study.store import write_plan

    for st in plan:  # one plan per study, beside its runs, before anything is trained: the stages below read it
        write_plan(plans[st])
    unique = list({r.run_dir: r for st in plan for r in plans[st].runs}.values())
    adopted = adopt_runs(unique, a.root, a.main_outputs, a.profile)
    if adopted:
        print(f"sensitivity: {len(adopted)} runs copied from the main study under {a.main_outputs} (same config "
              "and code), not retrained", file=sys.stderr)
    queue = training_queue([plans[st] for st in plan])
    train_queue(queue, a.jobs)
    train_min = timer.seconds / 60
    common = ["--profile", a.profile, "--backend", a.backend, "--outputs", str(a.root), "--params", str(a.params)]
    entries: list[dict[str, Any]] = []
    for st in plan:
        evaluate_study(st, common, a.jobs)
        entries.append({"name": st.name, "overrides": list(st.overrides), "combination": st is combo,
                        "study": where[st].as_posix(), "n_runs": len(plans[st].runs)})
    write_meta(index_path, {"profile": a.profile, "backend": a.backend, "n_seeds": a.n_seeds,
                            "strengths": list(a.strengths), "more": list(a.more), "alone": list(a.alone),
                            "studies": entries,
                            "trained_runs": sum(len(g) for g in queue), "adopted_runs": len(adopted),
                            "train_wall_min": round(train_min, 1),
                            "stage_wall_min": round(timer.seconds / 60, 1)})
    print(f"sensitivity: {len(plan)} studies ({a.n_seeds} seeds x {len(a.strengths)} strengths) in "
          f"{timer.seconds / 60:.1f} min -> {index_path}")


def _study_dir(root: str | Path, profile: str, backend: str, st: Study) -> Path:
    """Where the tables of study ``st`` live (its plan's variant under the sensitivity root)."""
    return study_root(root, profile, backend, study_plans(root, profile, backend, [st])[st].variant)


def _check_readings(ap: StageParser, readings: Sequence[str]) -> None:
    """Exit naming the closest reading when one is not in conf/reading/."""
    import difflib

    known = group_names("reading")
    for name in readings:
        try:
            parts = reading_parts(name)
        except ValueError as exc:
            ap.error(str(exc))
        for r in parts:
            if r in known:
                continue
            near = difflib.get_close_matches(r, known, n=1)
            ap.error(f"unknown reading {r!r}" + (f" (did you mean {near[0]!r}?)" if near else "")
                     + f"; known: {', '.join(sorted(known))}")
        _check_combined(ap, parts)


def _check_combined(ap: StageParser, parts: Sequence[str]) -> None:
    """Exit naming both readings and the key when readings studied together set it to different values."""
    from armrepro.config import ConfigError
    from armrepro.validation.readings import check_selection

    try:
        check_selection(list(parts))
    except ConfigError as exc:
        ap.error(str(exc))


if __name__ == "__main__":
    main()
