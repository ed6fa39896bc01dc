"""Stage ``backend-compare``: evaluate the reference runs of the backend comparison.

    python -m armrepro.stages.backend_compare --profile paper --backend sb3 --algos td3 ddpg \\
        --strength 1.0 --n-seeds 16        # every option defaults to params.yaml (reference, evaluate)

The reference runs (``outputs/runs/<profile>-reference/<backend>``, trained by the ``train-reference``
stage with the other backend) get exactly the evaluate stage's treatment: the same 100 reaches of
7.5 cm targets with each run's evaluation seed, and their learning curves. Writes
``<study>/backend_compare/{runs,curves}.csv`` (the main study's root, ``--main-backend``) (the columns of the evaluate stage's tables), one MCAP
log per run under ``outputs/backend_compare/logs/`` and ``meta.json``; the report sets them against
the main study's runs of the same conditions. Finished reference runs are used, however many there
are (the report states n); none at all gives empty tables and a report section that says so.
Inputs are checked and outputs replaced as in the evaluate stage (``--allow-bad-inputs``).
"""

from __future__ import annotations

import sys

from armrepro.publish import tables
from armrepro.runs.identity import code_fingerprint, library_versions
from armrepro.stages.common import (Timer, at, inside, parser, run_frame, skip_bad_done, study_of, study_plan,
                                    write_csv, write_meta)
from armrepro.stages.evaluate import evaluate_runs
from armrepro.stages.grid import split_finished
from armrepro.stages.staging import staged
from armrepro.stages.train_reference import add_reference_args, read_request, reference_overrides, reference_root


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = parser("python -m armrepro.stages.backend_compare", __doc__.split("\n\n")[0],
                ("pipeline", "workers", "reference", "evaluate"), argv, backend_flag="--main-backend")
    add_reference_args(ap)
    ap.add_param("--n-reaches", type=int, help="reaches per controller")
    ap.add_param("--radius", type=float, help="target radius [m]")
    a = ap.parse_args(argv)
    if a.n_reaches < 1 or not a.radius > 0 or a.n_seeds < 0:
        ap.error("--n-reaches must be >= 1, --radius > 0 and --n-seeds >= 0")
    timer = Timer()
    root = reference_root(a.outputs, a.profile)
    grid = []
    if a.n_seeds > 0:  # the comparison's plan, written by the train-reference stage
        ref = reference_overrides(a.algos, a.strength, a.n_seeds, a.override)
        grid = list(study_plan(a.outputs, a.profile, a.backend, ref, "backend-compare", out_root=root).runs)
    st = split_finished(grid)
    bad_done = skip_bad_done("backend-compare", st, a.allow_partial, a.allow_bad_inputs)  # a damaged done.json
    finished = st.finished + ([r for r, _ in st.stale] if a.keep_stale else [])
    missing = st.missing + st.locked + ([] if a.keep_stale else st.stale)
    for r, why in st.locked:  # being trained now: never read, left out like a missing run
        print(f"backend-compare: {r.key.relpath}: {why}; left out", file=sys.stderr)
    study = study_of(a, "backend-compare")
    with staged(at(tables.COMPARE_DIR, study)) as (out,):
        results, bad = evaluate_runs("backend-compare", finished, out, tables.COMPARE_DIR,
                                     tables.COMPARE_LOGS, a.n_reaches, a.radius, a.jobs, a.allow_bad_inputs)
        bad = bad_done + bad
        write_csv(run_frame([r["run"] for r in results], tables.EVAL_RUN_COLUMNS),
                  inside(out, tables.COMPARE_RUNS, tables.COMPARE_DIR))
        write_csv(run_frame([x for r in results for x in r["curve"]], tables.EVAL_CURVE_COLUMNS),
                  inside(out, tables.COMPARE_CURVES, tables.COMPARE_DIR))
        backends = sorted({r["run"]["backend"] for r in results})
        write_meta(inside(out, tables.COMPARE_META, tables.COMPARE_DIR), {
            "profile": a.profile, "reference_root": root.as_posix(), "request": read_request(root),
            "backend": a.backend, "backends_found": backends, "algos": sorted(a.algos),
            "strength": a.strength, "n_seeds": a.n_seeds, "n_reaches": a.n_reaches, "radius": a.radius,
            "expected_runs": len(grid), "finished_runs": len(finished), "evaluated_runs": len(results),
            "missing_runs": [f"{r.key.relpath}: {why}" for r, why in missing],
            "stale_runs": [f"{r.key.relpath}: {why}" for r, why in st.stale] if a.keep_stale else [],
            "bad_inputs": bad, "n_bad_inputs": len(bad), "stage_wall_s": round(timer.seconds, 1),
            # the runs evaluated are of this code (stale ones only with --keep-stale, listed above)
            "code_fingerprint": code_fingerprint()["id"], "git_commit": library_versions().get("git_commit")})
    if backends and backends != [a.backend]:
        print(f"backend-compare: warning: reference runs were trained with {backends}, not {a.backend}")
    print(f"backend-compare: {len(results)} of {len(grid)} reference runs evaluated in {timer.seconds:.0f} s")


if __name__ == "__main__":
    main()
