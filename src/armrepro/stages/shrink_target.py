"""Stage ``shrink-target``: every controller on smaller targets, without retraining (paper §II.E).

    python -m armrepro.stages.shrink_target [--profile quick] [--n-reaches N] [--radii R ...]   # defaults: params.yaml

One env per radius, all with the run's evaluation seed (the same start posture and targets for
every radius), stepped in lockstep with one batched policy call; the seeds of a condition are
evaluated together on the batched arm (:mod:`armrepro.stages.batch_shrink`; ``--per-run``: one by
one with SB3 ``predict``, the reference, with the same results). Writes
``outputs/shrink_target/{reaches,runs}.csv`` and ``meta.json``, replaced together only when the stage
succeeds. A model that cannot be loaded stops the stage, naming the run and file, unless
``--allow-bad-inputs`` (then the run is skipped and listed in ``meta.json``).
"""

from __future__ import annotations

from typing import Any

from armrepro.config import env_kwargs
from armrepro.publish import tables
from armrepro.stages.common import (Timer, at, inside, key_columns, parser, run_frame, select_runs, write_csv,
                                    write_meta)
from armrepro.stages.inputs import (BadInputError, load_checked_controller, map_checked, skipped, stacked_starts,
                                    start_state)
from armrepro.stages.staging import staged
from armrepro.study.spec import RunSpec


Item = tuple[RunSpec, int, tuple[float, ...], bool]
GroupItem = tuple[list[RunSpec], int, tuple[float, ...], bool]


def _rows(run: RunSpec, df: Any) -> dict[str, Any]:
    """Reach rows and one summary row per radius of a run from its ``run_reaches_batch`` table ``df``."""
    from armrepro.runs.evaluation import summarize

    keys = key_columns(run)
    reach_rows = [{**keys, **r} for r in df.drop(columns="env").to_dict("records")]
    run_rows = []
    for radius, part in df.groupby("radius", sort=False):
        s = summarize(part)
        run_rows.append({**keys, "radius": radius, **{k: s[k] for k in
                         ("n_reaches", "fraction_success", "ttt_median", "ttt_q25", "ttt_q75")}})
    return {"reaches": reach_rows, "runs": run_rows}


def shrink_run(args: Item) -> dict[str, Any]:
    """All radii for one run alone (the per-run reference path): reach rows and one summary row per radius.

    ``args`` = (run, reaches per radius, radii [m], allow bad inputs); a model that cannot be loaded
    raises :class:`BadInputError`, or with bad inputs allowed gives ``{"bad_input": ...}``.
    """
    import torch

    from armrepro.runs.evaluation import run_reaches_batch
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
                           eval_seed(run.config.seed), start_state(run))
    return _rows(run, df)


def shrink_group(args: GroupItem) -> list[dict[str, Any]]:
    """All radii for the runs of one condition in one batched pass; per run what :func:`shrink_run` gives.

    ``args`` as for :func:`shrink_run`, with the group's runs first. Every run's model is loaded
    (checked) before the pass; a bad one raises, or with bad inputs allowed is skipped.
    """
    import torch

    from armrepro.runs.schedule import eval_seed
    from armrepro.stages.batch_eval import ExactActors
    from armrepro.stages.batch_shrink import run_reaches_radii

    runs, n_reaches, radii, allow_bad = args
    torch.set_num_threads(1)
    out: list[dict[str, Any] | None] = [None] * len(runs)
    used, models, starts = [], [], []
    for i, run in enumerate(runs):
        try:
            model, start = load_checked_controller(run), start_state(run)
        except BadInputError as exc:
            out[i] = skipped(exc, allow_bad)
            continue
        used.append(i)
        models.append(model)
        starts.append(start)
    if used:
        cfg = runs[used[0]].config
        actors = ExactActors(models, cfg)
        del models
        dfs = run_reaches_radii(actors, [env_kwargs(cfg, target_radius=r) for r in radii], n_reaches,
                                [eval_seed(runs[i].config.seed) for i in used], stacked_starts(starts))
        for i, df in zip(used, dfs, strict=True):
            out[i] = _rows(runs[i], df)
    return [r for r in out if r is not None]


def shrink_runs(runs: list[RunSpec], n_reaches: int, radii: tuple[float, ...], jobs: int, allow_bad: bool,
                per_run: bool = False) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """Every radius [m] for ``runs``: (results of the runs used, in order, bad inputs of the runs skipped).

    The runs of a condition are evaluated together (:func:`shrink_group`); ``per_run`` one by one
    (:func:`shrink_run`, the reference path: the same results).
    """
    from armrepro.stages.batch_eval import group_key, group_runs, map_groups

    if per_run:
        return map_checked("shrink-target", shrink_run, [(r, n_reaches, radii, allow_bad) for r in runs], jobs)
    def key(run: RunSpec) -> str | None:
        keys = [group_key(run, r) for r in radii]
        return None if None in keys else "|".join(k for k in keys if k is not None)

    groups = group_runs(runs, key)
    items = [([runs[i] for i in g], n_reaches, radii, allow_bad) for g in groups]
    return map_groups("shrink-target", shrink_group, items, len(runs), jobs, groups)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = parser("python -m armrepro.stages.shrink_target", __doc__.split("\n\n")[0],
                ("pipeline", "workers", "shrink_target"), argv)
    ap.add_param("--n-reaches", type=int, help="reaches per controller and radius")
    ap.add_param("--radii", type=float, nargs="+", help="target radii [m]")
    ap.add_argument("--per-run", action="store_true",
                    help="evaluate the runs one by one with SB3 predict (the reference path; same results, slower)")
    a = ap.parse_args(argv)
    if a.n_reaches < 1 or any(not r > 0 for r in a.radii):
        ap.error("--n-reaches must be >= 1 and every radius > 0 [m]")
    timer = Timer()
    sel = select_runs(a.profile, a.outputs, a.allow_partial, "shrink-target", a.study_backend, a.override,
                      a.keep_stale, a.allow_bad_inputs)
    runs, missing = sel.runs, sel.missing
    study = sel.study(a.outputs, a.profile, a.study_backend)
    with staged(at(tables.SHRINK_DIR, study)) as (out,):
        results, bad = shrink_runs(runs, a.n_reaches, tuple(a.radii), a.jobs, a.allow_bad_inputs, a.per_run)
        bad = sel.bad_inputs + bad  # a damaged done.json: skipped at the selection
        write_csv(run_frame([x for r in results for x in r["reaches"]], tables.SHRINK_REACH_COLUMNS),
                  inside(out, tables.SHRINK_REACHES, tables.SHRINK_DIR))
        write_csv(run_frame([x for r in results for x in r["runs"]], tables.SHRINK_RUN_COLUMNS),
                  inside(out, tables.SHRINK_RUNS, tables.SHRINK_DIR))
        write_meta(inside(out, tables.SHRINK_META, tables.SHRINK_DIR), {
            "profile": a.profile, "backend": a.study_backend, "variant": sel.variant, "radii": a.radii,
            "n_reaches": a.n_reaches, "finished_runs": len(runs), "evaluated_runs": len(results),
            "missing_runs": missing, "partial": bool(missing), "stale_runs": sel.stale, "bad_inputs": bad,
            "n_bad_inputs": len(bad), "stage_wall_s": round(timer.seconds, 1),
            "evaluation": "per-run" if a.per_run else "batched"})
    print(f"shrink-target: {len(results)} runs x {len(a.radii)} radii x {a.n_reaches} reaches "
          f"in {timer.seconds:.0f} s")


if __name__ == "__main__":
    main()
