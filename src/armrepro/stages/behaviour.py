"""Stage ``behaviour``: what every final controller does, in the four behaviours of paper §IV.A.

    python -m armrepro.stages.behaviour [--reaching-min 0.9] [--still-path 0.02] [--stop-share 0.5]

From each run's final-evaluation MCAP log (the one the evaluate stage lists), one label per
controller (:mod:`armrepro.analysis.behaviour`): reaching; parked on a joint stop; motionless in the
workspace; moving but missing; with the measures behind it (median hand path per reach, share of
steps on a joint stop, mean excitation, share of saturated commands, median final posture). The paper: failed controllers
"tended to remain nearly motionless near the limits of motion" with outputs "close to 0". Writes
``outputs/<profile>/<backend>/behaviour/{runs,counts}.csv`` and ``meta.json``, replaced together
only when the stage succeeds. A truncated or damaged log stops the stage, naming it, unless
``--allow-bad-inputs``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from armrepro.analysis.behaviour import LABELS, BehaviourRule, summarise
from armrepro.arm.params import ArmParams
from armrepro.publish import tables
from armrepro.runs.layout import RunKey
from armrepro.stages.common import (Timer, at, inside, log_stage_parser, run_frame, run_keys, study_of,
                                    study_plan, write_csv, write_meta)
from armrepro.stages.inputs import (BadInputError, note_skipped, read_checked_log, read_stage_table, skipped,
                                    stop_on_bad_input)
from armrepro.stages.staging import staged

GROUP = ["algo", "her", "strength", "condition"]


def classify_runs(eval_runs: pd.DataFrame, outputs: str | Path, arm: ArmParams, rule: BehaviourRule,
                  keys: Sequence[RunKey], allow_bad: bool = False) -> tuple[pd.DataFrame, list[dict[str, str]]]:
    """One row per run of ``eval_runs`` (BEHAV_RUN_COLUMNS) from its evaluation log, and the bad inputs;
    ``keys`` are the rows' runs (``stages.common.run_keys``: the plan's)."""
    rows, bad = [], []
    for key, row in zip(keys, eval_runs.itertuples(index=False)):
        run = key.relpath
        try:
            log = read_checked_log(run, Path(outputs) / str(row.mcap), int(row.n_reaches))
        except BadInputError as err:
            bad.append(skipped(err, allow_bad)["bad_input"])
            continue
        s = summarise(log.steps, log.reaches, arm.q_min, arm.q_max, rule)
        s["fraction_success"] = s.pop("success")
        rows.append({c: getattr(row, c) for c in tables.RUN_COLUMNS} | s)
    return run_frame(rows, tables.BEHAV_RUN_COLUMNS), bad


def counts(runs: pd.DataFrame) -> pd.DataFrame:
    """Per condition and strength, the number and share of runs with each label (every label listed)."""
    out = []
    for g, part in runs.groupby(GROUP, sort=True):
        for label in LABELS:
            n = int((part["label"] == label).sum())
            out.append({**dict(zip(GROUP, g)), "label": label, "n_runs": n, "fraction": n / len(part)})
    return run_frame(out, tables.BEHAV_COUNT_COLUMNS)


def tables_only_config(a: Any) -> Any:
    """The config of a study named by its tables alone (``--study``: no plan): the profile's, with the
    overrides that are not sweeps (the arm does not depend on the seed)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from armrepro.config import compose_config, normalize_overrides

    fixed = [o.input_line for o in OverridesParser.create().parse_overrides(normalize_overrides(a.override))
             if not o.is_sweep_override()]
    return compose_config([f"profile={a.profile}", f"backend={a.study_backend}", *fixed])


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = log_stage_parser("behaviour", __doc__, argv)
    ap.add_param("--reaching-min", type=float, help="a controller acquiring at least this share of targets is reaching")
    ap.add_param("--still-path", type=float, help="median hand path per reach [m] below which the hand is still")
    ap.add_param("--stop-share", type=float, help="share of steps on a joint stop that makes a still hand parked")
    a = ap.parse_args(argv)
    try:
        rule = BehaviourRule(reaching_min=a.reaching_min, still_path=a.still_path, stop_share=a.stop_share)
    except ValueError as e:
        ap.error(str(e))
    from armrepro.config import arm_params

    timer = Timer()
    study = study_of(a, "behaviour")
    table = at(tables.EVAL_RUNS, study)
    eval_runs = read_stage_table(table, tables.EVAL_RUN_COLUMNS, "behaviour", "evaluate")
    # the runs of the rows and the study's arm: the study's plan's (--study names a study by its tables alone:
    # no plan, and the arm is the profile's with the overrides)
    plan = None if a.study else study_plan(a.outputs, a.profile, a.study_backend, a.override, "behaviour")
    arm = arm_params(plan.runs[0].config if plan and plan.runs else tables_only_config(a))
    keys = run_keys(eval_runs, plan, table, "behaviour")
    with stop_on_bad_input("behaviour"):
        runs, bad = classify_runs(eval_runs, study, arm, rule, keys, a.allow_bad_inputs)
    note_skipped("behaviour", bad)
    with staged(at(tables.BEHAV_DIR, study)) as (out,):
        write_csv(runs, inside(out, tables.BEHAV_RUNS, tables.BEHAV_DIR))
        write_csv(counts(runs), inside(out, tables.BEHAV_COUNTS, tables.BEHAV_DIR))
        write_meta(inside(out, tables.BEHAV_META, tables.BEHAV_DIR), {
            "reaching_min": rule.reaching_min, "still_path_m": rule.still_path, "stop_share": rule.stop_share,
            "stop_tol_rad": rule.stop_tol, "saturated_low": rule.saturated_low,
            "saturated_high": rule.saturated_high, "q_min": list(arm.q_min), "q_max": list(arm.q_max),
            "n_runs": int(len(runs)), "bad_inputs": bad, "n_bad_inputs": len(bad),
            "stage_wall_s": round(timer.seconds, 1)})
    summary = ", ".join(f"{lab}: {int((runs['label'] == lab).sum())}" for lab in LABELS)
    print(f"behaviour: {len(runs)} controllers ({summary}) in {timer.seconds:.0f} s")


if __name__ == "__main__":
    main()
