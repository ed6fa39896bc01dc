"""Stage ``evaluate``: every trained controller on 100 reaches of 7.5 cm targets, to tables and MCAP.

    python -m armrepro.stages.evaluate [--profile quick] [--n-reaches N] [--radius R]   # defaults: params.yaml

Exploration is off and the arm continues from reach to reach, as in training; the evaluation env
uses the run's own evaluation seed (the same targets as its training-time evaluations). Writes
``outputs/eval/{reaches,runs,curves}.csv``, one MCAP log per run under ``outputs/eval/logs/`` and
``outputs/eval/meta.json`` (see :mod:`armrepro.tables`), all replaced together only when the stage
succeeds (:mod:`armrepro.stages.staging`). Each run's learning curve, final evaluation log and
model are checked first (:mod:`armrepro.stages.inputs`): a bad one stops the stage, naming the run
and file, unless ``--allow-bad-inputs``; then the run is skipped and listed in ``meta.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from armrepro import tables
from armrepro.config import env_kwargs
from armrepro.runs import layout
from armrepro.runs.identity import code_fingerprint
from armrepro.stages.common import (Timer, at, inside, key_columns, parser, run_frame, select_runs, write_csv,
                                    write_meta)
from armrepro.stages.grid import GridRun
from armrepro.stages.inputs import (BadInputError, check_final_log, load_checked_controller, map_checked,
                                    read_curve, skipped)
from armrepro.stages.staging import staged


def evaluate_run(args: tuple[GridRun, str, int, float, str, bool]) -> dict[str, Any]:
    """Evaluate one run; returns its reach rows, run row and learning-curve rows.

    ``args`` = (run, directory the MCAP logs are written under, reaches, target radius [m], that
    directory as the ``mcap`` column names it (relative to the study root), allow bad inputs).
    The run's learning curve, final evaluation log and model are checked first
    (:mod:`armrepro.stages.inputs`); a bad one raises :class:`BadInputError`, or with bad inputs
    allowed gives ``{"bad_input": ...}`` and no log.
    """
    import torch

    from armrepro.runs.evaluation import run_reaches, summarize
    from armrepro.logs import ReachLogWriter
    from armrepro.runs.identity import library_versions
    from armrepro.runs.schedule import eval_seed
    from armrepro.task import ArmReachEnv

    run, logs_dir, n_reaches, radius, logs_rel, allow_bad = args
    torch.set_num_threads(1)
    rd = run.run_dir
    try:
        curve = read_curve(run)
        check_final_log(run, curve)
        model = load_checked_controller(run)
    except BadInputError as exc:
        return skipped(exc, allow_bad)
    env = ArmReachEnv(**env_kwargs(run.config, target_radius=radius))
    log_rel = Path(logs_rel) / f"{run.key.relpath}.mcap"
    log_path = Path(logs_dir) / f"{run.key.relpath}.mcap"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"run": {"relpath": run.key.relpath, "config_hash": run.config_hash, "stage": "evaluate",
                    "run_dir": rd.as_posix(),
                    "n_reaches": str(n_reaches), "radius_m": repr(radius)},
            "versions": library_versions()}
    with ReachLogWriter(log_path, metadata=meta, upper_arm_length=env.params.upper_arm_length,
                        forearm_length=env.params.endpoint_from_elbow) as writer:
        reaches = run_reaches(lambda o: model.predict(o, deterministic=True)[0], env, n_reaches,
                              eval_seed(run.config.seed), log=writer)
    keys = key_columns(run)
    done = json.loads((rd / layout.DONE_FILE).read_text())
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


def evaluate_runs(stage: str, runs: list[GridRun], out: Path, stage_dir: Path, logs: Path, n_reaches: int,
                  radius: float, jobs: int,
                  allow_bad: bool) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """:func:`evaluate_run` over ``runs``: (results of the runs used, bad inputs of the runs skipped).

    ``out`` is where the stage's directory ``stage_dir`` is being written, ``logs`` the MCAP log
    directory (``tables`` paths). Exits naming the run and file at the first bad input unless
    ``allow_bad``; exits too when every run was skipped.
    """
    logs_dir, logs_rel = inside(out, logs, stage_dir), logs.relative_to(tables.OUTPUTS)
    items = [(r, str(logs_dir), n_reaches, radius, logs_rel.as_posix(), allow_bad) for r in runs]
    return map_checked(stage, evaluate_run, items, jobs)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = parser("python -m armrepro.stages.evaluate", __doc__.split("\n\n")[0],
                ("pipeline", "workers", "evaluate"), argv)
    ap.add_param("--n-reaches", type=int, help="reaches per controller")
    ap.add_param("--radius", type=float, help="target radius [m]")
    a = ap.parse_args(argv)
    if a.n_reaches < 1 or not a.radius > 0:
        ap.error("--n-reaches must be >= 1 and --radius > 0")
    timer = Timer()
    sel = select_runs(a.profile, a.outputs, a.allow_partial, "evaluate", a.study_backend, a.override, a.keep_stale)
    runs, missing = sel.runs, sel.missing
    study = sel.study(a.outputs, a.profile, a.study_backend)
    with staged(at(tables.EVAL_DIR, study)) as (out,):
        results, bad = evaluate_runs("evaluate", runs, out, tables.EVAL_DIR, tables.EVAL_LOGS, a.n_reaches,
                                     a.radius, a.jobs, a.allow_bad_inputs)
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
            "radius": a.radius, "expected_runs": len(runs) + len(missing), "finished_runs": len(runs),
            "evaluated_runs": len(results), "missing_runs": missing, "partial": bool(missing),
            "stale_runs": sel.stale, "bad_inputs": bad, "n_bad_inputs": len(bad),
            "code_fingerprint": code_fingerprint()["id"], "git_commit": versions.get("git_commit"),
            "versions": versions, "stage_wall_s": round(timer.seconds, 1),
        })
    print(f"evaluate: {len(results)} runs x {a.n_reaches} reaches in {timer.seconds:.0f} s -> {study}"
          + (f" ({len(bad)} skipped: unreadable inputs)" if bad else ""))


if __name__ == "__main__":
    main()
