"""Stage ``extra_training``: the paper's extra-training experiment (§IV.A) on the main study's controllers.

    python -m armrepro.stages.extra_training [--max-per-class 3] [--extra-fraction 1.0] [--borderline-max 0.9]

The paper: borderline controllers ("able to acquire some targets") given "additional training
time" learned "to acquire nearly 100 % of targets"; for controllers "that did not produce movement"
it "did not improve results". From the evaluate stage's table, a controller is *failed* when its
final success is 0 and *borderline* when it is above 0 and below ``--borderline-max``. Up to
``--max-per-class`` of each class per condition and strength (lowest seeds first) are trained on
for ``--extra-fraction`` x the profile's budget (paper: +100 000 steps), resumed exactly from each
run's own end state (:mod:`armrepro.runs.extension`), and evaluated on their own evaluation seed as
in training. ``--max-per-class 0`` turns the stage off (the quick default).

Runs go to ``outputs/runs/<profile>-extra/<backend>/...`` (never the main study's tree); the table
to ``outputs/<profile>/<backend>/extra_training/{runs.csv,meta.json}``. Finished extensions are
skipped, so the stage can be stopped and rerun.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pandas as pd

from armrepro.publish import tables
from armrepro.stages.common import (Timer, at, inside, parser, run_frame, runs_root, select_runs, spawn_map,
                                    write_csv, write_meta)
from armrepro.stages.inputs import (BadInputError, check_final_state, note_skipped, read_stage_table, skipped,
                                    stop_on_bad_input)
from armrepro.stages.staging import staged
from armrepro.study.spec import RunSpec

EXTRA_SUFFIX = "-extra"
REQUEST_FILE = "request.json"  # in the extra runs' root: what the stage was last asked for
FAILED, BORDERLINE = "failed", "borderline"


def classify(eval_runs: pd.DataFrame, borderline_max: float) -> pd.Series:
    """Per run: "failed" (final success 0), "borderline" (0 < success < ``borderline_max``) or "" (neither)."""
    s = eval_runs["fraction_success"].astype(float)
    return pd.Series(["" if v >= borderline_max else FAILED if v <= 0 else BORDERLINE for v in s],
                     index=eval_runs.index, dtype=object)


def pick(eval_runs: pd.DataFrame, borderline_max: float, max_per_class: int) -> pd.DataFrame:
    """The runs to train on: up to ``max_per_class`` per class, condition and strength, lowest seeds first."""
    df = eval_runs.assign(**{"class": classify(eval_runs, borderline_max)})
    df = df[df["class"] != ""].sort_values(["algo", "her", "strength", "class", "seed"], kind="stable")
    return df.groupby(["algo", "her", "strength", "class"], sort=False).head(max_per_class).reset_index(drop=True)


def extra_dir(run: RunSpec, profile: str) -> Path:
    """Where the extension of ``run`` lives: its path with ``outputs/runs/<profile>`` -> ``<profile>-extra``."""
    parts = list(run.run_dir.parts)
    i = len(parts) - 1 - parts[::-1].index(profile)  # the runs root's profile level
    return Path(*parts[:i], profile + EXTRA_SUFFIX, *parts[i + 1:])


def extend_group(args: tuple[list[RunSpec], list[str], int]) -> list[dict[str, Any]]:
    """Train one condition's picked runs on (:func:`armrepro.runs.extension.extend_runs`)."""
    from armrepro.runs.extension import extend_runs

    runs, outs, steps = args
    return extend_runs([r.config for r in runs], [r.run_dir for r in runs], [Path(o) for o in outs], steps)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = parser("python -m armrepro.stages.extra_training", __doc__.split("\n\n")[0],
                ("pipeline", "workers", "extra_training"), argv)
    ap.add_param("--max-per-class", type=int, help="controllers per class, condition and strength; 0 = off")
    ap.add_param("--extra-fraction", type=float, help="extra training steps as a fraction of the profile's budget")
    ap.add_param("--borderline-max", type=float, help="a controller below this final success (and above 0) is borderline")
    a = ap.parse_args(argv)
    if a.max_per_class < 0 or not a.extra_fraction > 0 or not 0 < a.borderline_max <= 1:
        ap.error("--max-per-class must be >= 0, --extra-fraction > 0 and --borderline-max in (0, 1]")
    timer = Timer()
    # the DVC output exists even when nothing is trained on (max-per-class 0, the quick default)
    write_meta(runs_root(a.outputs, a.profile + EXTRA_SUFFIX) / a.study_backend / REQUEST_FILE,
               {"max_per_class": a.max_per_class, "extra_fraction": a.extra_fraction,
                "borderline_max": a.borderline_max})
    sel = select_runs(a.profile, a.outputs, a.allow_partial, "extra_training", a.study_backend, a.override,
                      a.keep_stale, a.allow_bad_inputs)
    study = sel.study(a.outputs, a.profile, a.study_backend)
    eval_runs = read_stage_table(at(tables.EVAL_RUNS, study), tables.EVAL_RUN_COLUMNS, "extra_training", "evaluate")
    classes = classify(eval_runs, a.borderline_max)
    picked = pick(eval_runs, a.borderline_max, a.max_per_class) if a.max_per_class else eval_runs.iloc[0:0]
    used = {r.run_dir for r in sel.runs}
    groups: dict[Path, list[tuple[RunSpec, str]]] = {}
    bad: list[dict[str, str]] = []
    for row in picked.to_dict("records"):
        run = sel.plan.find(row["algo"], row["her"], row["strength"], row["seed"])
        if run is None or run.run_dir not in used:  # not a finished run now (skipped or missing above, listed there)
            continue
        try:  # in this process: a damaged end state is one message here, not a worker's traceback
            check_final_state(run)
        except BadInputError as exc:
            with stop_on_bad_input("extra_training"):
                bad.append(skipped(exc, a.allow_bad_inputs)["bad_input"])
            continue
        groups.setdefault(run.run_dir.parent, []).append((run, str(row["class"])))
    note_skipped("extra_training", bad)
    items = []
    for members in groups.values():
        runs = [r for r, _ in members]
        steps = max(1, round(a.extra_fraction * int(runs[0].config.profile.total_timesteps)))
        items.append((runs, [extra_dir(r, a.profile).as_posix() for r in runs], steps))
    n = sum(len(x[0]) for x in items)
    if n:
        print(f"extra_training: {n} controllers in {len(items)} conditions, +{items[0][2]} steps each",
              file=sys.stderr)
    done = spawn_map(extend_group, items, a.jobs, "extra_training", lambda r: f"{len(r)} controllers trained on")
    rows = []
    for members, results in zip(groups.values(), done):
        for (run, cls), res in zip(members, results):
            curve = pd.read_csv(run.run_dir / "learning_curve.csv")
            before = curve.iloc[-1]
            k = run.key
            rows.append({"algo": k.algo, "her": k.her, "strength": k.strength, "seed": k.seed,
                         "condition": k.condition, "class": cls, "steps_before": int(before["step"]),
                         "steps": int(res["steps"]), "fraction_success_before": float(res["fraction_success_before"]),
                         "fraction_success": float(res["fraction_success"]),
                         "ttt_median_before": float(before["ttt_median"]), "ttt_median": float(res["ttt_median"]),
                         "extra_wall_s": float(res["extra_wall_s"])})
    with staged(at(tables.EXTRA_DIR, study)) as (out,):
        write_csv(run_frame(rows, tables.EXTRA_RUN_COLUMNS), inside(out, tables.EXTRA_RUNS, tables.EXTRA_DIR))
        write_meta(inside(out, tables.EXTRA_META, tables.EXTRA_DIR), {
            "profile": a.profile, "backend": a.study_backend, "max_per_class": a.max_per_class,
            "extra_fraction": a.extra_fraction, "borderline_max": a.borderline_max, "n_runs": len(rows),
            "candidates": {c: int((classes == c).sum()) for c in (FAILED, BORDERLINE)},
            "bad_inputs": sel.bad_inputs + bad,  # a damaged done.json: skipped at the selection
            "stage_wall_s": round(timer.seconds, 1)})
    print(f"extra_training: {len(rows)} controllers trained on in {timer.seconds / 60:.1f} min -> {study}")


if __name__ == "__main__":
    main()
