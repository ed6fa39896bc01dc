"""Stage ``evaluate``: every trained controller on 100 reaches of 7.5 cm targets, to tables and MCAP.

    python -m armrepro.stages.evaluate [--profile quick] [--n-reaches N] [--radius R]   # defaults: params.yaml

Exploration is off and the arm continues from reach to reach, as in training; the evaluation env
uses the run's own evaluation seed (the same targets as its training-time evaluations). Writes
``outputs/eval/{reaches,runs,curves}.csv``, one MCAP log per run under ``outputs/eval/logs/`` and
``outputs/eval/meta.json`` (see :mod:`armrepro.tables`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from armrepro import tables
from armrepro.config import env_kwargs
from armrepro.runs import layout  # noqa: F401  (artifact names)
from armrepro.runs.identity import code_fingerprint
from armrepro.stages.common import (Timer, at, key_columns, map_runs, parser, run_frame, select_runs, write_csv,
                                    write_meta)
from armrepro.stages.grid import GridRun


def evaluate_run(args: tuple[GridRun, str, int, float, str]) -> dict[str, Any]:
    """Evaluate one run; returns its reach rows, run row and learning-curve rows.

    ``args`` = (run, study root, reaches, target radius [m], MCAP log directory relative to the
    study root).
    """
    import torch

    from armrepro.runs import load_controller
    from armrepro.runs.evaluation import run_reaches, summarize
    from armrepro.logs import ReachLogWriter
    from armrepro.runs.identity import library_versions
    from armrepro.runs.schedule import eval_seed
    from armrepro.task import ArmReachEnv

    run, outputs, n_reaches, radius, logs_rel = args
    torch.set_num_threads(1)
    rd = run.run_dir
    model = load_controller(rd)
    env = ArmReachEnv(**env_kwargs(run.config, target_radius=radius))
    log_rel = Path(logs_rel) / f"{run.key.relpath}.mcap"
    log_path = Path(outputs) / log_rel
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
    curve = pd.read_csv(rd / layout.CURVE_FILE)
    return {"reaches": [{**keys, **r} for r in reaches.to_dict("records")], "run": run_row,
            "curve": [{**keys, **r} for r in curve.to_dict("records")], "versions": done.get("versions", {})}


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
    logs_rel = tables.EVAL_LOGS.relative_to(tables.OUTPUTS).as_posix()
    results = map_runs(evaluate_run, [(r, str(study), a.n_reaches, a.radius, logs_rel) for r in runs],
                       a.jobs, "evaluate")
    write_csv(run_frame([x for r in results for x in r["reaches"]], tables.EVAL_REACH_COLUMNS),
              at(tables.EVAL_REACHES, study))
    write_csv(run_frame([r["run"] for r in results], tables.EVAL_RUN_COLUMNS), at(tables.EVAL_RUNS, study))
    write_csv(run_frame([x for r in results for x in r["curve"]], tables.EVAL_CURVE_COLUMNS),
              at(tables.EVAL_CURVES, study))
    versions = results[0]["versions"]
    write_meta(at(tables.EVAL_META, study), {
        "profile": a.profile, "backend": a.study_backend, "variant": sel.variant, "overrides": a.override,
        "n_seeds": runs[0].config.profile.n_seeds, "n_reaches": a.n_reaches,
        "radius": a.radius, "expected_runs": len(runs) + len(missing), "finished_runs": len(runs),
        "missing_runs": missing, "partial": bool(missing), "stale_runs": sel.stale,
        "code_fingerprint": code_fingerprint()["id"], "git_commit": versions.get("git_commit"),
        "versions": versions, "stage_wall_s": round(timer.seconds, 1),
    })
    print(f"evaluate: {len(runs)} runs x {a.n_reaches} reaches in {timer.seconds:.0f} s -> {study}")


if __name__ == "__main__":
    main()
