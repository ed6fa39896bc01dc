"""Stage ``evaluate``: every trained controller on 100 reaches of 7.5 cm targets, to tables and MCAP.

    python -m armrepro.stages.evaluate [--profile quick] [--n-reaches N] [--radius R]   # defaults: params.yaml

Exploration is off and the arm continues from reach to reach, as in training; the evaluation env
uses the run's own evaluation seed (the same targets as its training-time evaluations). Writes
``outputs/eval/{reaches,runs,curves}.csv``, one MCAP log per run under ``outputs/eval/logs/`` and
``outputs/eval/meta.json`` (see :mod:`armrepro.publish.tables`), all replaced together only when the stage
succeeds (:mod:`armrepro.stages.staging`). Each run's learning curve, final evaluation log and
model are checked first (:mod:`armrepro.stages.inputs`): a bad one stops the stage, naming the run
and file, unless ``--allow-bad-inputs``; then the run is skipped and listed in ``meta.json``.
The seeds of a condition are evaluated together on the batched arm (:mod:`armrepro.stages.batch_eval`);
``--per-run`` evaluates them one by one with SB3 ``predict``, the reference: the same reaches and logs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from armrepro.config import env_kwargs
from armrepro.publish import tables
from armrepro.runs import layout
from armrepro.runs.identity import code_fingerprint
from armrepro.stages.common import (Timer, at, inside, key_columns, parser, run_frame, select_runs, write_csv,
                                    write_meta)
from armrepro.stages.inputs import (BadInputError, check_final_log, load_checked_controller, map_checked,
                                    read_checked_done, read_curve, skipped, stacked_starts, start_state)
from armrepro.stages.staging import staged
from armrepro.study.spec import RunSpec


Item = tuple[RunSpec, str, int, float, str, bool]
GroupItem = tuple[list[RunSpec], str, int, float, str, bool]
#: the done.json keys a run's row in runs.csv is made of (armrepro.runs.done_record checks their values)
_DONE_KEYS = ("steps", "wall_s", "cpu_s", "peak_rss_mb")


def _checked_inputs(run: RunSpec) -> tuple[Any, Any]:
    """(learning curve, controller) of a run, checked (:mod:`armrepro.stages.inputs`); BadInputError if bad."""
    read_checked_done(run, _DONE_KEYS)  # what _result copies into runs.csv: checked before anything is evaluated
    curve = read_curve(run)
    check_final_log(run, curve)
    return curve, load_checked_controller(run)


def _open_log(run: RunSpec, logs_dir: str, logs_rel: str, n_reaches: int, radius: float,
              params: Any) -> tuple[Any, Path]:
    """(MCAP writer of the run's evaluation log, that log's path as the ``mcap`` column names it)."""
    from armrepro.logs import ReachLogWriter
    from armrepro.runs.identity import library_versions

    log_rel = Path(logs_rel) / f"{run.key.relpath}.mcap"
    log_path = Path(logs_dir) / f"{run.key.relpath}.mcap"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"run": {"relpath": run.key.relpath, "config_hash": run.config_hash, "stage": "evaluate",
                    "run_dir": run.run_dir.as_posix(),
                    "n_reaches": str(n_reaches), "radius_m": repr(radius)},
            "versions": library_versions()}
    writer = ReachLogWriter(log_path, metadata=meta, upper_arm_length=params.upper_arm_length,
                            forearm_length=params.endpoint_from_elbow)
    return writer, log_rel


def _result(run: RunSpec, curve: Any, reaches: Any, log_rel: Path) -> dict[str, Any]:
    """A run's reach rows, run row and learning-curve rows from its evaluated ``reaches``."""
    from armrepro.runs.evaluation import summarize

    keys = key_columns(run)
    done = read_checked_done(run, _DONE_KEYS)
    s = summarize(reaches)
    run_row = {**keys, **s, "trained": bool(reaches["success"].any()), "train_steps": done["steps"],
               "train_wall_s": done["wall_s"], "train_cpu_s": done["cpu_s"],
               "train_peak_rss_mb": done["peak_rss_mb"], "mcap": log_rel.as_posix(),
               "backend": done.get("backend", "sb3"), "seeds_per_process": done.get("n_seeds_batched", 1),
               "process_wall_s": done.get("condition_wall_s", done["wall_s"]),
               "process_cpu_s": done.get("condition_cpu_s", done["cpu_s"]),
               "process_peak_rss_mb": done.get("condition_peak_rss_mb", done["peak_rss_mb"])}
    return {"reaches": [{**keys, **r} for r in reaches.to_dict("records")], "run": run_row,
            "curve": [{**keys, **r} for r in curve.to_dict("records")], "versions": done.get("versions", {})}


def evaluate_run(args: Item) -> dict[str, Any]:
    """Evaluate one run alone (the per-run reference path); returns its reach rows, run row and curve rows.

    ``args`` = (run, directory the MCAP logs are written under, reaches, target radius [m], that
    directory as the ``mcap`` column names it (relative to the study root), allow bad inputs).
    The run's learning curve, final evaluation log and model are checked first
    (:mod:`armrepro.stages.inputs`); a bad one raises :class:`BadInputError`, or with bad inputs
    allowed gives ``{"bad_input": ...}`` and no log.
    """
    import torch

    from armrepro.runs.evaluation import run_reaches
    from armrepro.runs.schedule import eval_seed
    from armrepro.task import ArmReachEnv

    run, logs_dir, n_reaches, radius, logs_rel, allow_bad = args
    torch.set_num_threads(1)
    try:
        curve, model = _checked_inputs(run)
        start = start_state(run)
    except BadInputError as exc:
        return skipped(exc, allow_bad)
    env = ArmReachEnv(**env_kwargs(run.config, target_radius=radius))
    writer, log_rel = _open_log(run, logs_dir, logs_rel, n_reaches, radius, env.params)
    with writer:
        reaches = run_reaches(lambda o: model.predict(o, deterministic=True)[0], env, n_reaches,
                              eval_seed(run.config.seed), log=writer, start_state=start)
    return _result(run, curve, reaches, log_rel)


def evaluate_group(args: GroupItem) -> list[dict[str, Any]]:
    """Evaluate the runs of one condition (:func:`armrepro.stages.batch_eval.group_key`) in one batched pass.

    ``args`` as for :func:`evaluate_run`, with the group's runs first; one result per run, in
    order, each what :func:`evaluate_run` gives for it (the same reaches, rows and MCAP log). Every
    run's inputs are checked before the pass; a bad one raises, or with bad inputs allowed is
    skipped and the others are evaluated without it.
    """
    from contextlib import ExitStack

    import torch

    from armrepro.batched.evaluation import run_reaches_batched
    from armrepro.runs.schedule import eval_seed
    from armrepro.stages.batch_eval import ExactActors
    from armrepro.task import ArmReachEnv

    runs, logs_dir, n_reaches, radius, logs_rel, allow_bad = args
    torch.set_num_threads(1)
    out: list[dict[str, Any] | None] = [None] * len(runs)
    used: list[tuple[int, Any]] = []
    models, starts = [], []
    for i, run in enumerate(runs):
        try:
            curve, model = _checked_inputs(run)
            start = start_state(run)
        except BadInputError as exc:
            out[i] = skipped(exc, allow_bad)
            continue
        used.append((i, curve))
        models.append(model)
        starts.append(start)
    if used:
        cfg = runs[used[0][0]].config
        actors = ExactActors(models, cfg)
        del models
        kwargs = env_kwargs(cfg, target_radius=radius)
        params = ArmReachEnv(**kwargs).params
        seeds = [eval_seed(runs[i].config.seed) for i, _ in used]
        with ExitStack() as stack:
            writers, rels = [], []
            for i, _ in used:
                w, rel = _open_log(runs[i], logs_dir, logs_rel, n_reaches, radius, params)
                writers.append(stack.enter_context(w))
                rels.append(rel)
            reach_tables = run_reaches_batched(actors, kwargs, n_reaches, seeds, writers, stacked_starts(starts))
        for (i, curve), rel, reaches in zip(used, rels, reach_tables, strict=True):
            out[i] = _result(runs[i], curve, reaches, rel)
    return [r for r in out if r is not None]


def evaluate_runs(stage: str, runs: list[RunSpec], out: Path, stage_dir: Path, logs: Path, n_reaches: int,
                  radius: float, jobs: int, allow_bad: bool,
                  per_run: bool = False) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """Evaluate ``runs``: (results of the runs used, in order, bad inputs of the runs skipped).

    The runs of a condition are evaluated together (:func:`evaluate_group`, one group per worker
    job); ``per_run`` evaluates them one by one instead (:func:`evaluate_run`, the reference path:
    the same results). ``out`` is where the stage's directory ``stage_dir`` is being written,
    ``logs`` the MCAP log directory (``tables`` paths). Exits naming the run and file at the first
    bad input unless ``allow_bad``; exits too when every run was skipped.
    """
    from armrepro.stages.batch_eval import group_key, group_runs, map_groups

    logs_dir, logs_rel = inside(out, logs, stage_dir), logs.relative_to(tables.OUTPUTS)
    if per_run:
        items = [(r, str(logs_dir), n_reaches, radius, logs_rel.as_posix(), allow_bad) for r in runs]
        return map_checked(stage, evaluate_run, items, jobs)
    groups = group_runs(runs, lambda r: group_key(r, radius))
    group_items = [([runs[i] for i in g], str(logs_dir), n_reaches, radius, logs_rel.as_posix(), allow_bad)
                   for g in groups]
    return map_groups(stage, evaluate_group, group_items, len(runs), jobs, groups)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = parser("python -m armrepro.stages.evaluate", __doc__.split("\n\n")[0],
                ("pipeline", "workers", "evaluate"), argv)
    ap.add_param("--n-reaches", type=int, help="reaches per controller")
    ap.add_param("--radius", type=float, help="target radius [m]")
    ap.add_argument("--per-run", action="store_true",
                    help="evaluate the runs one by one with SB3 predict (the reference path; same results, slower)")
    a = ap.parse_args(argv)
    if a.n_reaches < 1 or not a.radius > 0:
        ap.error("--n-reaches must be >= 1 and --radius > 0")
    timer = Timer()
    sel = select_runs(a.profile, a.outputs, a.allow_partial, "evaluate", a.study_backend, a.override, a.keep_stale,
                      a.allow_bad_inputs)
    runs, missing = sel.runs, sel.missing
    study = sel.study(a.outputs, a.profile, a.study_backend)
    with staged(at(tables.EVAL_DIR, study)) as (out,):
        results, bad = evaluate_runs("evaluate", runs, out, tables.EVAL_DIR, tables.EVAL_LOGS, a.n_reaches,
                                     a.radius, a.jobs, a.allow_bad_inputs, a.per_run)
        bad = sel.bad_inputs + bad  # a damaged done.json: skipped at the selection
        write_csv(run_frame([x for r in results for x in r["reaches"]], tables.EVAL_REACH_COLUMNS),
                  inside(out, tables.EVAL_REACHES, tables.EVAL_DIR))
        write_csv(run_frame([r["run"] for r in results], tables.EVAL_RUN_COLUMNS),
                  inside(out, tables.EVAL_RUNS, tables.EVAL_DIR))
        write_csv(run_frame([x for r in results for x in r["curve"]], tables.EVAL_CURVE_COLUMNS),
                  inside(out, tables.EVAL_CURVES, tables.EVAL_DIR))
        versions = results[0]["versions"]
        write_meta(inside(out, tables.EVAL_META, tables.EVAL_DIR), {
            "profile": a.profile, "backend": a.study_backend, "variant": sel.variant, "overrides": a.override,
            "n_seeds": runs[0].config.profile.n_seeds, "n_reaches": a.n_reaches,
            "radius": a.radius, "expected_runs": len(runs) + len(missing) + len(sel.bad_inputs),
            "finished_runs": len(runs),
            "evaluated_runs": len(results), "missing_runs": missing, "partial": bool(missing),
            "stale_runs": sel.stale, "bad_inputs": bad, "n_bad_inputs": len(bad),
            "code_fingerprint": code_fingerprint()["id"], "git_commit": versions.get("git_commit"),
            "versions": versions, "stage_wall_s": round(timer.seconds, 1),
            "evaluation": "per-run" if a.per_run else "batched",
        })
    print(f"evaluate: {len(results)} runs x {a.n_reaches} reaches in {timer.seconds:.0f} s -> {study}"
          + (f" ({len(bad)} skipped: unreadable inputs)" if bad else ""))


if __name__ == "__main__":
    main()
