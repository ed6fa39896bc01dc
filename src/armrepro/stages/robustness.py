"""Stage ``robustness``: how robust is "trained"? Every final controller on independent target sequences.

    python -m armrepro.stages.robustness [--n-sequences 10] [--n-reaches 100] [--radius R]   # defaults: params.yaml

A controller is *trained* (Table I) when it acquires at least one target in the final 100-reach
evaluation: one target sequence, the run's own (``armrepro.runs.schedule.eval_seed``). A weak
controller's single success there can be chance, e.g. a target that spawned on the hand. This
stage evaluates every finished run's final controller (exploration off, the evaluate stage's env
and radius) on ``--n-sequences`` further sequences of ``--n-reaches`` reaches each. Sequence j of
run seed s starts from the hard reset with :func:`sequence_seed` (s, j): a numpy ``SeedSequence``
of ``[s, SEQUENCE_TAG, j]``, whose tag differs from the evaluation seed's (0xE7A1) and from the
batched trainer's stream tags (0xB1..0xB5), and whose entropy is never the bare seed s (the
training env's stream), so no sequence repeats the main evaluation's or a training stream.

Writes ``outputs/<profile>/<backend>[/<variant>]/robustness/sequences.csv`` (one row per run x
sequence), ``cells.csv`` (one row per condition x strength: the single-sequence trained count, the
expected trained fraction over sequences with its spread, the same without successes at t = 0,
and the share of the main evaluation's trained runs trained only by successes at t = 0, from the
evaluate stage's tables when they are there) and ``meta.json``, replaced together only when the
stage succeeds. A success *at t = 0* (time to target 0) is a reach whose start posture already put
the hand in the target and the arm stayed there for the dwell; ``n_start_inside`` counts every
reach that started inside. No MCAP logs are written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from armrepro.config import env_kwargs
from armrepro.publish import tables
from armrepro.runs import layout
from armrepro.runs.done_record import read_done
from armrepro.stages.common import (Timer, at, inside, key_columns, parser, run_frame, select_runs, study_of, write_csv,
                                    write_meta)
from armrepro.stages.inputs import (BadInputError, load_checked_controller, read_curve, skipped, stacked_starts,
                                    start_state)
from armrepro.stages.staging import staged
from armrepro.study.spec import RunSpec

#: SeedSequence tag of the robustness sequences (``[seed, SEQUENCE_TAG, j]``); not 0xE7A1 (eval_seed)
#: nor 0xB1..0xB5 (batched training streams). A trailing 0 adds nothing to a SeedSequence's entropy,
#: so sequence 0 is ``SeedSequence([seed, SEQUENCE_TAG])``: the tag alone keeps it apart from those.
SEQUENCE_TAG = 0x50B5
#: time to target [s] at or below which a success counts as "at t = 0" (the hand started inside)
AT_START_TOL = 1e-9
GROUP = ["algo", "her", "strength", "condition"]
KEYS = ["algo", "her", "strength", "seed"]

GroupItem = tuple[list[RunSpec], int, int, float, bool]


def sequence_seed(seed: int, sequence: int) -> int:
    """Evaluation-env seed of robustness sequence ``sequence`` of run seed ``seed`` (see the module docstring)."""
    if sequence < 0:
        raise ValueError(f"sequence must be >= 0, got {sequence}")
    return int(np.random.SeedSequence([int(seed), SEQUENCE_TAG, int(sequence)]).generate_state(1)[0])


def at_start(reaches: pd.DataFrame) -> pd.Series:
    """Per reach: a success with time to target 0 (the hand started inside the target and stayed)."""
    ttt = pd.to_numeric(reaches["time_to_target"], errors="coerce")
    return _bool(reaches["success"]) & (ttt <= AT_START_TOL)


def start_inside(reaches: pd.DataFrame, upper_arm: float, forearm: float) -> np.ndarray:
    """Per reach: the hand at the start posture is inside the target (the env's test; lengths [m])."""
    from armrepro.arm import hand_point

    out = []
    for q1, q2, tx, ty, r in reaches[["start_q1", "start_q2", "target_x", "target_y", "radius"]].itertuples(
            index=False):
        # the env tests the float32 observation of the posture (achieved_goal)
        hx, hy = hand_point(upper_arm, forearm, float(np.float32(q1)), float(np.float32(q2)))
        out.append(bool(np.hypot(hx - tx, hy - ty) < r))
    return np.asarray(out, dtype=bool)


def sequence_row(reaches: pd.DataFrame, upper_arm: float, forearm: float) -> dict[str, Any]:
    """The SEQUENCE columns after the run keys of one sequence's ``run_reaches`` table."""
    ok = _bool(reaches["success"])
    n_ok, n_t0 = int(ok.sum()), int(at_start(reaches).sum())
    return {"n_reaches": len(reaches), "fraction_success": n_ok / len(reaches) if len(reaches) else np.nan,
            "n_success": n_ok, "trained": n_ok > 0,
            "n_start_inside": int(start_inside(reaches, upper_arm, forearm).sum()),
            "n_success_from_inside": n_t0, "trained_excluding_inside": n_ok - n_t0 > 0}


def _bool(s: pd.Series) -> pd.Series:
    if s.dtype == bool:
        return s
    return s.map(lambda v: str(v).strip().lower() in {"true", "1", "1.0"}).astype(bool)


def _main_trained(curve: pd.DataFrame) -> bool:
    """Trained by the run's own final evaluation: the last learning-curve point has a success."""
    return bool(float(curve["fraction_success"].iloc[-1]) > 0.0)


def evaluate_group(args: GroupItem) -> list[dict[str, Any]]:
    """The runs of one condition on every sequence in one batched pass; per run its sequence rows.

    ``args`` = (runs, sequences, reaches per sequence, target radius [m], allow bad inputs). The K
    runs x J sequences are K*J arms of one :func:`armrepro.batched.evaluation.run_reaches_batched`
    pass, each with its run's actor (:class:`ExactActors`: the actions SB3 ``predict`` gives), so
    a sequence's reaches are those of ``run_reaches`` with :func:`sequence_seed`. A run whose
    learning curve or model is bad raises, or with bad inputs allowed gives ``{"bad_input": ...}``.
    """
    import torch

    from armrepro.batched.evaluation import run_reaches_batched
    from armrepro.stages.batch_eval import ExactActors
    from armrepro.task import ArmReachEnv

    runs, n_seq, n_reaches, radius, allow_bad = args
    torch.set_num_threads(1)
    out: list[dict[str, Any] | None] = [None] * len(runs)
    used: list[tuple[int, bool]] = []
    models, starts = [], []
    for i, run in enumerate(runs):
        try:
            curve, model, start = read_curve(run), load_checked_controller(run), start_state(run)
        except BadInputError as exc:
            out[i] = skipped(exc, allow_bad)
            continue
        used.append((i, _main_trained(curve)))
        models.append(model)
        starts.append(start)
    if used:
        cfg = runs[used[0][0]].config
        actors = ExactActors([m for m in models for _ in range(n_seq)], cfg)  # arm i*J + j: run i, sequence j
        del models
        kwargs = env_kwargs(cfg, target_radius=radius)
        params = ArmReachEnv(**kwargs).params
        seeds = [sequence_seed(runs[i].config.seed, j) for i, _ in used for j in range(n_seq)]
        begin = stacked_starts(starts)  # every sequence of a run starts where its training ended, or seeded
        tables_ = run_reaches_batched(actors, kwargs, n_reaches, seeds, None,
                                      None if begin is None else np.repeat(begin, n_seq, axis=0))  # no logs
        for u, (i, main) in enumerate(used):
            keys = key_columns(runs[i])
            rows = [{**keys, "sequence": j, "sequence_seed": seeds[u * n_seq + j],
                     **sequence_row(tables_[u * n_seq + j], params.upper_arm_length, params.endpoint_from_elbow)}
                    for j in range(n_seq)]
            out[i] = {"sequences": rows, "main": {**keys, "trained": main}}
    return [r for r in out if r is not None]


def robustness_runs(runs: list[RunSpec], n_seq: int, n_reaches: int, radius: float, jobs: int,
                    allow_bad: bool) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """Every sequence for ``runs``, one condition per worker job: (results of the runs used, bad inputs)."""
    from armrepro.stages.batch_eval import group_key, group_runs, map_groups

    groups = group_runs(runs, lambda r: group_key(r, radius))
    items = [([runs[i] for i in g], n_seq, n_reaches, radius, allow_bad) for g in groups]
    return map_groups("robustness", evaluate_group, items, len(runs), jobs, groups)


def _keyed(df: pd.DataFrame) -> pd.DataFrame:
    """Run keys in canonical types (her bool, strength float, seed int) for joins across tables."""
    df = df.copy()
    df["her"] = _bool(df["her"])
    df["strength"] = pd.to_numeric(df["strength"]).astype(float).round(4)
    df["seed"] = pd.to_numeric(df["seed"]).astype(int)
    return df


def main_evaluation(main_curve: pd.DataFrame, eval_runs: pd.DataFrame | None,
                    eval_reaches: pd.DataFrame | None) -> pd.DataFrame:
    """Per run: its keys (RUN_COLUMNS), ``trained`` in the main evaluation, ``trained_source`` and
    ``only_at_start`` (1.0: trained and every success at t = 0; 0.0: not so; NaN: unknown).

    ``main_curve``: keys + ``trained`` from each run's learning curve; ``eval_runs`` /
    ``eval_reaches``: the evaluate stage's tables (None when absent). The evaluate stage's
    ``trained`` is used for the runs it lists, the learning curve's for the others;
    ``only_at_start`` needs the evaluate stage's reaches of the run.
    """
    out = _keyed(main_curve)[[*tables.RUN_COLUMNS, "trained"]].assign(trained_source="learning_curve")
    out["trained"] = _bool(out["trained"])
    if eval_runs is not None and len(eval_runs):
        ev = _keyed(eval_runs)[[*KEYS, "trained"]].rename(columns={"trained": "ev"})
        out = out.merge(ev, on=KEYS, how="left")
        has = out["ev"].notna()
        out.loc[has, "trained"] = _bool(out.loc[has, "ev"]).to_numpy()
        out.loc[has, "trained_source"] = "evaluate"
        out = out.drop(columns="ev")
    out["trained"] = out["trained"].astype(bool)
    out["only_at_start"] = np.nan
    if eval_reaches is not None and len(eval_reaches):
        rch = _keyed(eval_reaches)
        rch = rch.assign(ok=_bool(rch["success"]), t0=at_start(rch))
        per = rch.groupby(KEYS).agg(n_ok=("ok", "sum"), n_t0=("t0", "sum")).reset_index()
        per["only"] = ((per["n_ok"] > 0) & (per["n_ok"] == per["n_t0"])).astype(float)
        out = out.drop(columns="only_at_start").merge(per[[*KEYS, "only"]], on=KEYS, how="left")
        out["only_at_start"] = out["only"].where(out["trained_source"] == "evaluate", np.nan)
        out = out.drop(columns="only")
    return out


def _spread(values: np.ndarray, prefix: str) -> dict[str, float]:
    """Mean, min, max and 2.5 / 97.5 percentiles of per-sequence fractions, as ``<prefix>_*`` columns."""
    lo, hi = np.percentile(values, [2.5, 97.5])
    return {f"{prefix}_mean": float(values.mean()), f"{prefix}_min": float(values.min()),
            f"{prefix}_max": float(values.max()), f"{prefix}_p025": float(lo), f"{prefix}_p975": float(hi)}


def cells(sequences: pd.DataFrame, main: pd.DataFrame) -> pd.DataFrame:
    """One row per condition x strength (ROBUST_CELL_COLUMNS) from the sequence rows and :func:`main_evaluation`.

    The trained fraction of a sequence is (runs trained on it) / (runs of the cell); its mean over
    the sequences is the expected trained fraction of one evaluation of these controllers.
    ``single_share_only_at_start`` = main-evaluation trained runs with only successes at t = 0 /
    main-evaluation trained runs (NaN when none is trained or a run's reaches are unknown).
    """
    seq = _keyed(sequences)
    seq["trained"], seq["trained_excluding_inside"] = _bool(seq["trained"]), _bool(seq["trained_excluding_inside"])
    main = _keyed(main)
    rows = []
    for g, part in seq.groupby(GROUP, sort=True):
        n_runs = int(part["seed"].nunique())
        per_seq = part.groupby("sequence")
        frac = per_seq["trained"].sum().to_numpy(dtype=float) / n_runs
        frac_x = per_seq["trained_excluding_inside"].sum().to_numpy(dtype=float) / n_runs
        per_run = part.groupby("seed")["trained"].mean()
        m = main.merge(part[KEYS].drop_duplicates(), on=KEYS)
        if len(m) != n_runs:
            raise ValueError(f"{g}: the main evaluation has {len(m)} of the cell's {n_runs} runs")
        k = int(m["trained"].sum())
        only = m.loc[m["trained"], "only_at_start"]
        k_only = float(only.sum()) if m["only_at_start"].notna().all() else np.nan
        rows.append({**dict(zip(GROUP, g)), "n_runs": n_runs, "n_sequences": int(part["sequence"].nunique()),
                     "single_trained": k, "single_source": "+".join(sorted(set(m["trained_source"]))),
                     **_spread(frac, "trained_fraction"), **_spread(frac_x, "trained_fraction_excl_inside"),
                     "n_runs_always_trained": int((per_run == 1.0).sum()),
                     "n_runs_never_trained": int((per_run == 0.0).sum()),
                     "single_trained_only_at_start": k_only,
                     "single_share_only_at_start": k_only / k if k else np.nan})
    return run_frame(rows, tables.ROBUST_CELL_COLUMNS)


def _optional_table(path: Path, columns: list[str]) -> pd.DataFrame | None:
    """An evaluate-stage table if it is there with ``columns`` (None otherwise: the stage goes on without it)."""
    if not path.is_file():
        return None
    try:
        df = pd.read_csv(path)
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    return df if all(c in df.columns for c in columns) else None


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = parser("python -m armrepro.stages.robustness", __doc__.split("\n\n")[0],
                ("pipeline", "workers", "evaluate", "robustness"), argv)  # robustness.n-reaches wins
    ap.add_param("--n-sequences", type=int, help="independent target sequences per controller")
    ap.add_param("--n-reaches", type=int, help="reaches per sequence")
    ap.add_param("--radius", type=float, help="target radius [m] (the evaluate stage's)")
    a = ap.parse_args(argv)
    radius = a.radius
    if a.n_sequences < 0 or a.n_reaches < 1 or not radius > 0:
        ap.error("--n-sequences must be >= 0 (0: off), --n-reaches >= 1 and --radius > 0")
    timer = Timer()
    if a.n_sequences == 0:  # off (the quick default): the DVC outputs exist, empty, and the report says so
        study = study_of(a, "robustness")
        with staged(at(tables.ROBUST_DIR, study)) as (out,):
            write_csv(pd.DataFrame(columns=tables.ROBUST_SEQUENCE_COLUMNS),
                      inside(out, tables.ROBUST_SEQUENCES, tables.ROBUST_DIR))
            write_csv(pd.DataFrame(columns=tables.ROBUST_CELL_COLUMNS), inside(out, tables.ROBUST_CELLS, tables.ROBUST_DIR))
            write_meta(inside(out, tables.ROBUST_META, tables.ROBUST_DIR), {
                "profile": a.profile, "backend": a.study_backend, "overrides": a.override, "n_sequences": 0,
                "off": True, "n_reaches": a.n_reaches, "radius": radius, "evaluated_runs": 0})
        print(f"robustness: off (--n-sequences 0) -> {study}")
        return
    sel = select_runs(a.profile, a.outputs, a.allow_partial, "robustness", a.study_backend, a.override, a.keep_stale,
                      a.allow_bad_inputs)
    runs = sel.runs
    study = sel.study(a.outputs, a.profile, a.study_backend)
    eval_runs = _optional_table(at(tables.EVAL_RUNS, study), tables.RUN_COLUMNS + ["trained"])
    eval_reaches = _optional_table(at(tables.EVAL_REACHES, study), tables.RUN_COLUMNS + ["success", "time_to_target"])
    with staged(at(tables.ROBUST_DIR, study)) as (out,):
        results, bad = robustness_runs(runs, a.n_sequences, a.n_reaches, radius, a.jobs, a.allow_bad_inputs)
        bad = sel.bad_inputs + bad  # a damaged done.json: skipped at the selection
        seqs = run_frame([x for r in results for x in r["sequences"]], tables.ROBUST_SEQUENCE_COLUMNS)
        main_ev = main_evaluation(run_frame([r["main"] for r in results], tables.RUN_COLUMNS + ["trained"]),
                                  eval_runs, eval_reaches)
        table = cells(seqs, main_ev)
        write_csv(seqs, inside(out, tables.ROBUST_SEQUENCES, tables.ROBUST_DIR))
        write_csv(table, inside(out, tables.ROBUST_CELLS, tables.ROBUST_DIR))
        done = read_done(runs[0].run_dir / layout.DONE_FILE)  # checked at the selection: read as checked
        write_meta(inside(out, tables.ROBUST_META, tables.ROBUST_DIR), {
            "profile": a.profile, "backend": a.study_backend, "variant": sel.variant, "overrides": a.override,
            "n_sequences": a.n_sequences, "n_reaches": a.n_reaches, "radius": radius,
            "sequence_seed": f"SeedSequence([seed, {SEQUENCE_TAG:#x}, sequence]).generate_state(1)[0]",
            "at_start_tol_s": AT_START_TOL, "finished_runs": len(runs), "evaluated_runs": len(results),
            "missing_runs": sel.missing, "partial": bool(sel.missing), "stale_runs": sel.stale,
            "bad_inputs": bad, "n_bad_inputs": len(bad),
            "main_trained_from": "evaluate" if eval_runs is not None else "learning_curve",
            "main_reaches_from": "evaluate" if eval_reaches is not None else None,
            "git_commit": done.get("versions", {}).get("git_commit"), "stage_wall_s": round(timer.seconds, 1)})
    print(f"robustness: {len(results)} runs x {a.n_sequences} sequences x {a.n_reaches} reaches "
          f"in {timer.seconds:.0f} s -> {study}")


if __name__ == "__main__":
    main()
