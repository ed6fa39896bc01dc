"""Saturation over training from learning curves: which evaluations have every command exactly on a bound.

A deterministic actor whose six commands are exactly 0 or 1, k of them at 1, with the hand never inside its
target, earns ``n_steps * (step_reward - activation_weight * sqrt(k))`` per reach (-17.25 for k = 1 on the
paper's task), so an evaluation whose mean return equals that value is an actor on its bounds. The rule misses
a saturated actor whose hand is parked inside some targets, so it gives a lower bound.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from armrepro.diagnosis import numerics as nm

KEYS = ["algo", "her", "strength", "seed"]


def mark(curves: pd.DataFrame, n_steps: int, step_reward: float, activation_weight: float) -> pd.DataFrame:
    """``curves`` (one row per run and evaluation) with ``bounds_k`` (k or NaN) and ``on_bounds`` (bool)."""
    out = curves.copy()
    out["bounds_k"] = [nm.bounds_pattern(float(r), n_steps, step_reward, activation_weight) for r in out["mean_return"]]
    out["bounds_k"] = out["bounds_k"].astype("Float64")
    out["on_bounds"] = out["bounds_k"].notna().astype(bool)
    return out


def trained(curves: pd.DataFrame) -> pd.Series:
    """Per run (KEYS): trained by its final evaluation (a success), the project's Table I rule."""
    last = curves.sort_values("step").groupby(KEYS, sort=True).tail(1).set_index(KEYS)
    return (last["fraction_success"] > 0).rename("trained")


def share_over_training(marked: pd.DataFrame, label: str) -> pd.DataFrame:
    """Per condition, evaluation step and outcome (trained / failed / all): runs, and share of them on the bounds."""
    tr = trained(marked)
    m = marked.join(tr, on=KEYS)
    rows = []
    for (algo, her, strength), g in m.groupby(["algo", "her", "strength"], sort=True):
        for group, gg in (("trained", g[g["trained"]]), ("failed", g[~g["trained"]]), ("all", g)):
            for step, s in gg.groupby("step", sort=True):
                rows.append({"study": label, "algo": algo, "her": bool(her), "strength": float(strength),
                             "group": group, "step": int(step), "sim_minutes": round(float(s["sim_minutes"].iloc[0]), 1),
                             "n_runs": len(s), "share_on_bounds": float(s["on_bounds"].mean()),
                             "share_all_off": float((s["bounds_k"] == 0).fillna(False).mean())})
    return pd.DataFrame(rows)


def per_run(marked: pd.DataFrame, label: str) -> pd.DataFrame:
    """Per run: trained, evaluations on the bounds, the first and the sustained on-bounds step, the k series."""
    tr = trained(marked)
    rows = []
    for key, g in marked.sort_values("step").groupby(KEYS, sort=True):
        flags = g["on_bounds"].to_numpy()
        steps = g["step"].to_numpy()
        first, stuck = nm.first_true(flags), nm.sustained_onset(flags)
        rows.append(dict(zip(KEYS, key)) | {
            "study": label, "trained": bool(tr.loc[key]), "evals_on_bounds": int(flags.sum()),
            "first_on_bounds_step": None if first is None else int(steps[first]),
            "on_bounds_from_step": None if stuck is None else int(steps[stuck]),
            "bounds_k_series": " ".join("-" if pd.isna(k) else str(int(k)) for k in g["bounds_k"])})
    return pd.DataFrame(rows)


def ddpg_her(curves: pd.DataFrame) -> pd.DataFrame:
    """The DDPG-HER rows of a learning-curves table (``her`` read as a bool however it was written)."""
    her = curves["her"].map(lambda v: str(v).strip().lower() in {"true", "1", "1.0"})
    return curves[(curves["algo"].astype(str) == "ddpg") & her].assign(her=True)


__all__ = ["KEYS", "ddpg_her", "mark", "per_run", "share_over_training", "trained"]
