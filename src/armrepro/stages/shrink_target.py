"""Stage ``shrink-target``: every controller on smaller targets, without retraining (paper §II.E).

    python -m armrepro.stages.shrink_target [--profile quick] [--n-reaches N] [--radii R ...]   # defaults: params.yaml

One env per radius, all with the run's evaluation seed (the same start posture and targets for
every radius), stepped in lockstep with one batched policy call. Writes
``outputs/shrink_target/{reaches,runs}.csv`` and ``meta.json``, replaced together only when the stage
succeeds. A model that cannot be loaded stops the stage, naming the run and file, unless
``--allow-bad-inputs`` (then the run is skipped and listed in ``meta.json``).
"""

from __future__ import annotations

from typing import Any

from armrepro import tables
from armrepro.config import env_kwargs
from armrepro.stages.common import (Timer, at, inside, key_columns, parser, run_frame, select_runs, write_csv,
                                    write_meta)
from armrepro.stages.grid import GridRun
from armrepro.stages.inputs import BadInputError, load_checked_controller, map_checked, skipped
from armrepro.stages.staging import staged


def shrink_run(args: tuple[GridRun, int, tuple[float, ...], bool]) -> dict[str, Any]:
    """All radii for one run: reach rows and one summary row per radius.

    ``args`` = (run, reaches per radius, radii [m], allow bad inputs); a model that cannot be loaded
    raises :class:`BadInputError`, or with bad inputs allowed gives ``{"bad_input": ...}``.
    """
    import torch

    from armrepro.runs.evaluation import run_reaches_batch, summarize
    from armrepro.runs.schedule import eval_seed
    from armrepro.task import ArmReachEnv

    run, n_reaches, radii, allow_bad = args
    torch.set_num_threads(1)
    try:
        model = load_checked_controller(run)
    except BadInputError as exc:
        return skipped(exc, allow_bad)
    envs = [ArmReachEnv(**env_kwargs(run.config, target_radius=r)) for r in radii]
    df = run_reaches_batch(lambda o: model.predict(o, deterministic=True)[0], envs, n_reaches,
                           eval_seed(run.config.seed))
    keys = key_columns(run)
    reach_rows = [{**keys, **r} for r in df.drop(columns="env").to_dict("records")]
    run_rows = []
    for radius, part in df.groupby("radius", sort=False):
        s = summarize(part)
        run_rows.append({**keys, "radius": radius, **{k: s[k] for k in
                         ("n_reaches", "fraction_success", "ttt_median", "ttt_q25", "ttt_q75")}})
    return {"reaches": reach_rows, "runs": run_rows}


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = parser("python -m armrepro.stages.shrink_target", __doc__.split("\n\n")[0],
                ("pipeline", "workers", "shrink_target"), argv)
    ap.add_param("--n-reaches", type=int, help="reaches per controller and radius")
    ap.add_param("--radii", type=float, nargs="+", help="target radii [m]")
    a = ap.parse_args(argv)
    if a.n_reaches < 1 or any(not r > 0 for r in a.radii):
        ap.error("--n-reaches must be >= 1 and every radius > 0 [m]")
    timer = Timer()
    sel = select_runs(a.profile, a.outputs, a.allow_partial, "shrink-target", a.study_backend, a.override,
                      a.keep_stale)
    runs, missing = sel.runs, sel.missing
    study = sel.study(a.outputs, a.profile, a.study_backend)
    with staged(at(tables.SHRINK_DIR, study)) as (out,):
        items = [(r, a.n_reaches, tuple(a.radii), a.allow_bad_inputs) for r in runs]
        results, bad = map_checked("shrink-target", shrink_run, items, a.jobs)
        write_csv(run_frame([x for r in results for x in r["reaches"]], tables.SHRINK_REACH_COLUMNS),
                  inside(out, tables.SHRINK_REACHES, tables.SHRINK_DIR))
        write_csv(run_frame([x for r in results for x in r["runs"]], tables.SHRINK_RUN_COLUMNS),
                  inside(out, tables.SHRINK_RUNS, tables.SHRINK_DIR))
        write_meta(inside(out, tables.SHRINK_META, tables.SHRINK_DIR), {
            "profile": a.profile, "backend": a.study_backend, "variant": sel.variant, "radii": a.radii,
            "n_reaches": a.n_reaches, "finished_runs": len(runs), "evaluated_runs": len(results),
            "missing_runs": missing, "partial": bool(missing), "stale_runs": sel.stale, "bad_inputs": bad,
            "n_bad_inputs": len(bad), "stage_wall_s": round(timer.seconds, 1)})
    print(f"shrink-target: {len(results)} runs x {len(a.radii)} radii x {a.n_reaches} reaches "
          f"in {timer.seconds:.0f} s")


if __name__ == "__main__":
    main()
