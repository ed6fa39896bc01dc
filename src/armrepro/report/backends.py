"""The backend comparison (issue 6): the main study's runs against reference runs of the same
conditions trained with the other backend, computed from the stage tables (no formatting).

Per condition, on per-run values: final fraction success and time to target (the evaluate stage's
100 reaches; time to target over the runs that have one) with the two-sided Mann-Whitney U test,
the Hodges-Lehmann shift (main minus reference) and its bootstrap 95 % interval; the trained count
with Fisher's exact test; the area under the learning curve (mean success over checkpoints) with
Mann-Whitney U; and at every checkpoint of the learning curve a Mann-Whitney U test on success,
Holm-adjusted over the checkpoints of the condition. A p-value above 0.05 is absence of evidence of
a difference at that n, not proof of equality: the shift interval says how large a difference the
data still allow.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from armrepro.report import stats
from armrepro.report.results import backend_names, cell

ALPHA = 0.05


def _metric(name: str, a: np.ndarray, b: np.ndarray) -> dict:
    qa, qb = stats.quartiles(a), stats.quartiles(b)
    lo, hi = stats.shift_interval(a, b)
    return {"metric": name, "main_q25": qa[0], "main_median": qa[1], "main_q75": qa[2], "main_n": qa[3],
            "ref_q25": qb[0], "ref_median": qb[1], "ref_q75": qb[2], "ref_n": qb[3],
            "p": stats.mann_whitney(a, b), "shift": stats.hodges_lehmann(a, b), "shift_lo": lo, "shift_hi": hi}


def curve_area(curves: pd.DataFrame) -> pd.Series:
    """Per seed: mean fraction success over the checkpoints of its learning curve."""
    if curves.empty:
        return pd.Series(dtype=float)
    return curves.groupby("seed")["fraction_success"].mean()


def comparison(main_runs: pd.DataFrame, main_curves: pd.DataFrame, ref_runs: pd.DataFrame,
               ref_curves: pd.DataFrame, strength: float) -> pd.DataFrame:
    """One row per condition x metric present in the reference runs (see the module docstring)."""
    rows = []
    for c in sorted(ref_runs["condition"].unique()) if len(ref_runs) else []:
        m, r = cell(main_runs, c, strength), cell(ref_runs, c, strength)
        mc, rc = cell(main_curves, c, strength), cell(ref_curves, c, strength)
        base = {"condition": c, "strength": strength, "main_backend": backend_names(m), "ref_backend": backend_names(r)}
        for name, col in (("final fraction success", "fraction_success"), ("final time to target [s]", "ttt_median")):
            rows.append({**base, **_metric(name, m[col].to_numpy(float), r[col].to_numpy(float))})
        rows.append({**base, **_metric("learning-curve area (mean success over checkpoints)",
                                       curve_area(mc).to_numpy(float), curve_area(rc).to_numpy(float))})
        km, kr = int(m["trained"].sum()), int(r["trained"].sum())
        _, p = stats.fisher_exact(km, len(m), kr, len(r))
        rows.append({**base, "metric": "trained (>= 1 target acquired)", "main_k": km, "main_n": len(m),
                     "ref_k": kr, "ref_n": len(r), "p": p})
    return pd.DataFrame(rows)


def checkpoint_tests(main_curves: pd.DataFrame, ref_curves: pd.DataFrame, strength: float) -> pd.DataFrame:
    """Per condition x checkpoint: median success of each backend, Mann-Whitney p and Holm-adjusted p."""
    rows = []
    for c in sorted(ref_curves["condition"].unique()) if len(ref_curves) else []:
        mc, rc = cell(main_curves, c, strength), cell(ref_curves, c, strength)
        part = []
        for minute in sorted(set(rc["sim_minutes"].round(6)) & set(mc["sim_minutes"].round(6))):
            a = mc[np.isclose(mc["sim_minutes"], minute)]["fraction_success"].to_numpy(float)
            b = rc[np.isclose(rc["sim_minutes"], minute)]["fraction_success"].to_numpy(float)
            part.append({"condition": c, "strength": strength, "sim_minutes": minute,
                         "main_median": float(np.median(a)), "ref_median": float(np.median(b)),
                         "main_n": a.size, "ref_n": b.size, "p": stats.mann_whitney(a, b)})
        adj = stats.holm([x["p"] for x in part])
        for x, q in zip(part, adj):
            x["p_holm"] = float(q)
        rows += part
    return pd.DataFrame(rows, columns=["condition", "strength", "sim_minutes", "main_median", "ref_median",
                                       "main_n", "ref_n", "p", "p_holm"])


def curve_verdict(tests: pd.DataFrame, condition: str) -> tuple[int, int, float]:
    """(checkpoints whose Holm-adjusted p < 0.05, checkpoints tested, smallest adjusted p)."""
    t = tests[tests["condition"] == condition]
    if t.empty:
        return (0, 0, math.nan)
    q = t["p_holm"].to_numpy(float)
    return (int(np.sum(q < ALPHA)), int(len(t)), float(np.nanmin(q)) if np.isfinite(q).any() else math.nan)
