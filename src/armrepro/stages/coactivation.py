"""Stage ``coactivation``: how successful controllers use the muscles (paper §III.D, Supp. Figs 1-3).

    python -m armrepro.stages.coactivation [--profile quick] [--backend batched] [--study DIR] [--min-success 0.9] [--active 0.1] [--low 0.05] [--high 0.95]

From the evaluation MCAP logs of controllers with final success > ``min_success``: the
distribution of commanded activations (the action, i.e. the excitations the controller sends;
the paper calls them "relative activations") per muscle, the fraction of commands below ``low`` or
above ``high``, and the distribution of the number of muscles active (command > ``active``) per
time step. The t = 0 sample of each reach (no command yet) is left out. Grouped by algorithm,
HER and strength. The fractions and counts are also written over the movement only
(``*_movement.csv``: the steps of a successful reach up to its time to target, every step of a failed
one), a reading of the paper, which does not say whether the steps after acquisition count. Writes ``outputs/coactivation/*.csv`` and ``meta.json``, replaced together only when
the stage succeeds. Every log read must be complete (all its reaches, CRCs intact): a truncated or
damaged one stops the stage, naming the run and the log, unless ``--allow-bad-inputs`` (then the
run is left out and listed in ``meta.json``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from armrepro.arm import MUSCLE_NAMES
from armrepro.publish import tables
from armrepro.runs.layout import RunKey
from armrepro.stages.common import (Timer, at, inside, log_stage_parser, run_frame, run_keys, study_of,
                                    study_plan, write_csv, write_meta)
from armrepro.stages.inputs import (BadInputError, note_skipped, read_checked_log, read_stage_table, skipped,
                                    stop_on_bad_input)
from armrepro.stages.staging import staged

GROUP = ["algo", "her", "strength", "condition"]
N_BINS = 20


def commands(eval_runs: pd.DataFrame, outputs: str | Path, min_success: float, keys: Sequence[RunKey],
             allow_bad: bool = False) -> tuple[pd.DataFrame, pd.DataFrame, list[dict[str, str]]]:
    """(selected runs, commanded excitations per time step with the run's group columns, bad inputs).

    ``keys`` are the runs of the rows of ``eval_runs`` (``stages.common.run_keys``: the plan's). Each
    selected run's evaluation log must be complete, with the ``n_reaches`` reaches of its row;
    otherwise :class:`BadInputError` names the run and the log, or, with ``allow_bad``, the run is
    left out and listed in the third element.
    """
    chosen = (eval_runs["fraction_success"] > min_success).to_numpy()
    sel = eval_runs[chosen].copy()
    frames, bad, used = [], [], []
    for i, key, row in zip(sel.index, [k for k, c in zip(keys, chosen) if c], sel.itertuples(index=False)):
        run = key.relpath
        try:
            log = read_checked_log(run, Path(outputs) / str(row.mcap), int(row.n_reaches))
        except BadInputError as err:
            bad.append(skipped(err, allow_bad)["bad_input"])
            continue
        used.append(i)
        steps = log.steps[log.steps["step"] >= 1]
        exc = steps[[f"exc_{m}" for m in MUSCLE_NAMES]].set_axis(list(MUSCLE_NAMES), axis=1)
        exc["movement"] = movement_mask(steps, log.reaches)
        for c in GROUP + ["seed"]:
            exc[c] = getattr(row, c)
        frames.append(exc)
    cols = GROUP + ["seed", *MUSCLE_NAMES, "movement"]
    cmds = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=cols)
    return sel.loc[used], cmds, bad


def movement_mask(steps: pd.DataFrame, reaches: pd.DataFrame) -> np.ndarray:
    """Per step: True while the reach is still moving to its target (t <= time to target [s]; a failed reach: always)."""
    ttt = reaches.set_index("reach")["time_to_target"].astype(float)
    ok = reaches.set_index("reach")["success"].astype(bool)
    limit = np.where(ok.reindex(steps["reach"]).to_numpy(), ttt.reindex(steps["reach"]).to_numpy(), np.inf)
    return steps["t"].to_numpy(float) <= limit + 1e-9


def histograms(cmds: pd.DataFrame) -> pd.DataFrame:
    """Per group and muscle: counts in 20 bins of width 0.05 on [0, 1] (1.0 in the last bin)."""
    edges = np.linspace(0.0, 1.0, N_BINS + 1)
    rows = []
    for g, part in cmds.groupby(GROUP, sort=True):
        for m in MUSCLE_NAMES:
            counts, _ = np.histogram(np.clip(part[m].to_numpy(float), 0, 1), bins=edges)
            for lo, hi, c in zip(edges[:-1], edges[1:], counts):
                rows.append({**dict(zip(GROUP, g)), "muscle": m, "bin_lo": lo, "bin_hi": hi, "count": int(c),
                             "fraction": c / max(len(part), 1)})
    return run_frame(rows, tables.COACT_HIST_COLUMNS)


def extremes(cmds: pd.DataFrame, low: float, high: float) -> pd.DataFrame:
    """Per group and muscle (and all muscles): fractions of commands < low, > high, either."""
    rows = []
    for g, part in cmds.groupby(GROUP, sort=True):
        for m in [*MUSCLE_NAMES, "all"]:
            v = part[list(MUSCLE_NAMES)].to_numpy(float).ravel() if m == "all" else part[m].to_numpy(float)
            below, above = float(np.mean(v < low)), float(np.mean(v > high))
            rows.append({**dict(zip(GROUP, g)), "muscle": m, "n_commands": int(v.size), "frac_below": below,
                         "frac_above": above, "frac_extreme": below + above})
    return run_frame(rows, tables.COACT_EXTREME_COLUMNS)


def n_active(cmds: pd.DataFrame, threshold: float) -> pd.DataFrame:
    """Per group: distribution of the number of muscles commanded above ``threshold`` (0..6)."""
    rows = []
    for g, part in cmds.groupby(GROUP, sort=True):
        k = (part[list(MUSCLE_NAMES)].to_numpy(float) > threshold).sum(axis=1)
        counts = np.bincount(k, minlength=len(MUSCLE_NAMES) + 1)
        for n, c in enumerate(counts):
            rows.append({**dict(zip(GROUP, g)), "n_active": n, "count": int(c), "fraction": c / max(k.size, 1)})
    return run_frame(rows, tables.COACT_NACTIVE_COLUMNS)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = log_stage_parser("coactivation", __doc__, argv)
    ap.add_param("--min-success", type=float, help="include controllers above this final success")
    ap.add_param("--active", type=float, help="a muscle is active above this command")
    ap.add_param("--low", type=float, help="share of commands below this")
    ap.add_param("--high", type=float, help="share of commands above this")
    a = ap.parse_args(argv)
    if not (0 <= a.low < a.high <= 1 and 0 <= a.active <= 1 and 0 <= a.min_success <= 1):
        ap.error("need 0 <= low < high <= 1 and active, min-success in [0, 1]")
    timer = Timer()
    study = study_of(a, "coactivation")
    table = at(tables.EVAL_RUNS, study)
    eval_runs = read_stage_table(table, tables.EVAL_RUN_COLUMNS, "coactivation", "evaluate")
    # the runs of the rows: the study's plan's (--study names a study by its tables alone: no plan)
    plan = None if a.study else study_plan(a.outputs, a.profile, a.study_backend, a.override, "coactivation")
    keys = run_keys(eval_runs, plan, table, "coactivation")
    with stop_on_bad_input("coactivation"):
        sel, cmds, bad = commands(eval_runs, study, a.min_success, keys, a.allow_bad_inputs)
    note_skipped("coactivation", bad)
    with staged(at(tables.COACT_DIR, study)) as (out,):
        write_csv(histograms(cmds), inside(out, tables.COACT_HIST, tables.COACT_DIR))
        write_csv(extremes(cmds, a.low, a.high), inside(out, tables.COACT_EXTREMES, tables.COACT_DIR))
        write_csv(n_active(cmds, a.active), inside(out, tables.COACT_NACTIVE, tables.COACT_DIR))
        move = cmds[cmds["movement"].astype(bool)] if len(cmds) else cmds
        write_csv(extremes(move, a.low, a.high), inside(out, tables.COACT_EXTREMES_MOVE, tables.COACT_DIR))
        write_csv(n_active(move, a.active), inside(out, tables.COACT_NACTIVE_MOVE, tables.COACT_DIR))
        write_csv(sel[["algo", "her", "strength", "seed", "condition", "fraction_success"]],
                  inside(out, tables.COACT_RUNS, tables.COACT_DIR))
        write_meta(inside(out, tables.COACT_META, tables.COACT_DIR), {
            "min_success": a.min_success, "active_threshold": a.active, "low": a.low, "high": a.high,
            "n_runs": int(len(sel)), "n_time_steps": int(len(cmds)),
            "n_time_steps_movement": int(cmds["movement"].astype(bool).sum()) if len(cmds) else 0,
            "signal": "commanded excitation (action)",
            "bad_inputs": bad, "n_bad_inputs": len(bad), "stage_wall_s": round(timer.seconds, 1)})
    print(f"coactivation: {len(sel)} controllers, {len(cmds)} time steps in {timer.seconds:.0f} s")


if __name__ == "__main__":
    main()
