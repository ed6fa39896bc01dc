"""The numbers behind every table and figure, computed from the stage tables (no formatting).

Aggregation across runs of a condition (an algorithm x HER x strength cell): median and 25th-75th
percentiles (numpy linear interpolation). A run's time to target at a checkpoint is the median over
its successful reaches and is NaN when it had none; such runs are left out of the time-to-target
median, and ``n_value`` says how many runs had a value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from armrepro.analysis.behaviour import BehaviourRule
from armrepro.report import paper, stats
from armrepro.report.conditions import StudyConditions, present


@dataclass(frozen=True)
class Saturation:
    """Median share of saturated commands over some controllers, and the cut the behaviour stage used."""

    median: float
    low: float  # a command below this is saturated (fraction of full excitation)
    high: float  # a command above this is saturated


def saturation(runs: pd.DataFrame, meta: dict[str, Any] | None) -> Saturation | None:
    """The median ``saturated_share`` of behaviour rows ``runs`` with the stage's cut; None without values."""
    if runs.empty or "saturated_share" not in runs or runs["saturated_share"].isna().all():
        return None
    rule, meta = BehaviourRule(), meta or {}
    return Saturation(float(runs["saturated_share"].median()), float(meta.get("saturated_low", rule.saturated_low)),
                      float(meta.get("saturated_high", rule.saturated_high)))


def cell(df: pd.DataFrame, condition: str, strength: float) -> pd.DataFrame:
    """Rows of one condition at one strength (fraction of able-bodied force)."""
    return df[(df["condition"] == condition) & np.isclose(df["strength"].astype(float), strength)]


def _vs_paper(k: int, n: int, condition: str, strength: float) -> tuple[float, int | None, int, float]:
    """(paper fraction, paper k, paper n, Fisher p of k/n vs the paper): nan / None when the paper lacks the cell."""
    pk, pn = paper.table_i_count(condition, strength), int(paper.SEEDS_PER_CONDITION.number)
    if pk is None:
        return math.nan, None, pn, math.nan
    return float(paper.TABLE_I[(condition, strength)]), pk, pn, stats.fisher_exact(k, n, pk, pn)[1]


def table_i(runs: pd.DataFrame, conds: StudyConditions | None = None) -> pd.DataFrame:
    """Table I: per strength x condition (``conds``, default: the runs'), trained k/n, Wilson 95 % CI, paper value,
    Fisher vs paper."""
    rows = []
    conds = conds or present(runs)
    for s in conds.strengths:
        for c in conds.labels:
            part = cell(runs, c, s)
            k, n = int(part["trained"].sum()), int(len(part))
            lo, hi = stats.wilson_interval(k, n)
            pf, pk, pn, p_vs = _vs_paper(k, n, c, s)
            rows.append({"strength": s, "condition": c, "k": k, "n": n,
                         "fraction": k / n if n else math.nan, "ci_lo": lo, "ci_hi": hi,
                         "paper": pf, "paper_k": pk, "paper_n": pn, "p_vs_paper": p_vs})
    return pd.DataFrame(rows, columns=["strength", "condition", "k", "n", "fraction", "ci_lo", "ci_hi", "paper",
                                       "paper_k", "paper_n", "p_vs_paper"])


def table_i_start_sensitivity(runs: pd.DataFrame, reaches: pd.DataFrame,
                              conds: StudyConditions | None = None) -> pd.DataFrame:
    """Table I recounted without the reaches that succeeded at t = 0 (target reached at the start).

    A reach whose start posture already puts the hand in the target succeeds with time to target 0
    if the arm merely stays there for the dwell time. Per strength x condition: trained k/n as in
    Table I, runs trained only by such reaches, k/n without them, and Fisher p of that vs the paper.
    """
    rows = []
    conds = conds or present(runs)
    for s in conds.strengths:
        for c in conds.labels:
            part, rch = cell(runs, c, s), cell(reaches, c, s)
            ok = rch[rch["success"]]
            moving = ok[ok["time_to_target"].astype(float) > 1e-9]
            seeds_any, seeds_moving = set(ok["seed"]), set(moving["seed"])
            n = int(len(part))
            k_all = int(part["trained"].sum())
            k_moving = int(part["seed"].isin(seeds_moving).sum())
            pf, pk, pn, p_vs = _vs_paper(k_moving, n, c, s)
            rows.append({"strength": s, "condition": c, "n": n, "k": k_all,
                         "k_start_only": len(seeds_any - seeds_moving), "k_moving": k_moving,
                         "reaches_ok": int(len(ok)), "reaches_ok_at_start": int(len(ok) - len(moving)),
                         "paper": pf, "paper_k": pk, "paper_n": pn, "p_vs_paper": p_vs})
    return pd.DataFrame(rows, columns=["strength", "condition", "n", "k", "k_start_only", "k_moving", "reaches_ok",
                                       "reaches_ok_at_start", "paper", "paper_k", "paper_n", "p_vs_paper"])


def her_tests(runs: pd.DataFrame, conds: StudyConditions | None = None) -> pd.DataFrame:
    """HER vs no HER per algorithm x strength: trained counts, Fisher odds ratio and p (ours, paper's; nan if the
    paper lacks either cell)."""
    rows = []
    conds = conds or present(runs)
    for s in conds.strengths:
        for a in conds.pairs:
            no, her = cell(runs, a.no_her, s), cell(runs, a.her, s)
            k0, n0, k1, n1 = int(no["trained"].sum()), len(no), int(her["trained"].sum()), len(her)
            odds, p = stats.fisher_exact(k1, n1, k0, n0)
            pn = int(paper.SEEDS_PER_CONDITION.number)
            pk1, pk0 = paper.table_i_count(a.her, s), paper.table_i_count(a.no_her, s)
            pp = math.nan if pk1 is None or pk0 is None else stats.fisher_exact(pk1, pn, pk0, pn)[1]
            rows.append({"strength": s, "algo": a.label, "k_no_her": k0, "n_no_her": n0, "k_her": k1, "n_her": n1,
                         "odds_ratio": odds, "p": p, "paper_p": pp})
    return pd.DataFrame(rows, columns=["strength", "algo", "k_no_her", "n_no_her", "k_her", "n_her", "odds_ratio", "p",
                                       "paper_p"])


def _minutes(df: pd.DataFrame) -> pd.DataFrame:
    return df.assign(sim_minutes=df["sim_minutes"].astype(float).round(6))


def curve_bands(curves: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(success band, time-to-target band) per condition x strength x simulated minute."""
    c = _minutes(curves)
    by = ["condition", "strength"]
    return (stats.band(c, by, "sim_minutes", "fraction_success"),
            stats.band(c, by, "sim_minutes", "ttt_median"))


def shrink_bands(shrink: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(success band, time-to-target band) per condition x strength x target radius [m]."""
    s = shrink.assign(radius=shrink["radius"].astype(float).round(6))
    by = ["condition", "strength"]
    return stats.band(s, by, "radius", "fraction_success"), stats.band(s, by, "radius", "ttt_median")


def plateau(success_band: pd.DataFrame, condition: str, strength: float, fraction: float = 0.95) -> float:
    """Simulated minutes until the median success curve first reaches 95 % of its final value."""
    b = cell(success_band, condition, strength)
    return stats.plateau_time(b["sim_minutes"].to_numpy(float), b["median"].to_numpy(float), fraction)


def final_summary(runs: pd.DataFrame, curves: pd.DataFrame, conds: StudyConditions | None = None) -> pd.DataFrame:
    """Per strength x condition: final success and time to target (quartiles over runs), plateau time."""
    sb, _ = curve_bands(curves)
    rows = []
    conds = conds or present(runs, curves)
    for s in conds.strongest_first:
        for c in conds.labels:
            part = cell(runs, c, s)
            q25, q50, q75, n = stats.quartiles(part["fraction_success"].to_numpy(float))
            t25, t50, t75, nt = stats.quartiles(part["ttt_median"].to_numpy(float))
            b = cell(sb, c, s)
            rows.append({"strength": s, "condition": c, "n": int(len(part)), "success_q25": q25,
                         "success_median": q50, "success_q75": q75, "ttt_q25": t25, "ttt_median": t50,
                         "ttt_q75": t75, "n_ttt": nt, "plateau_min": plateau(sb, c, s),
                         "last_min": float(b["sim_minutes"].max()) if len(b) else math.nan})
    return pd.DataFrame(rows, columns=["strength", "condition", "n", "success_q25", "success_median", "success_q75",
                                       "ttt_q25", "ttt_median", "ttt_q75", "n_ttt", "plateau_min", "last_min"])


def her_curve_tests(runs: pd.DataFrame, conds: StudyConditions | None = None) -> pd.DataFrame:
    """Mann-Whitney U (two-sided) HER vs no HER on final success and time to target, per algo x strength."""
    rows = []
    conds = conds or present(runs)
    for s in conds.strongest_first:
        for a in conds.pairs:
            no, her = cell(runs, a.no_her, s), cell(runs, a.her, s)
            rows.append({"strength": s, "algo": a.label,
                         "p_success": stats.mann_whitney(her["fraction_success"], no["fraction_success"]),
                         "p_ttt": stats.mann_whitney(her["ttt_median"], no["ttt_median"])})
    return pd.DataFrame(rows, columns=["strength", "algo", "p_success", "p_ttt"])


def shrink_summary(shrink: pd.DataFrame) -> pd.DataFrame:
    """Median [IQR] success and median time to target per strength x condition x radius [m]."""
    sb, tb = shrink_bands(shrink)
    if sb.empty:
        return pd.DataFrame(columns=["condition", "strength", "radius", "n", "success_median", "success_q25",
                                     "success_q75", "ttt_median", "n_ttt"])
    m = sb.merge(tb[["condition", "strength", "radius", "median", "n_value"]],
                 on=["condition", "strength", "radius"], suffixes=("", "_ttt"))
    return m.rename(columns={"median": "success_median", "q25": "success_q25", "q75": "success_q75",
                             "median_ttt": "ttt_median", "n_value_ttt": "n_ttt"})[
        ["condition", "strength", "radius", "n", "success_median", "success_q25", "success_q75",
         "ttt_median", "n_ttt"]]


def backend_names(df: pd.DataFrame) -> str:
    """The training backends of these runs, joined with "+" ("n/a" if unknown)."""
    names = sorted({str(b) for b in df.get("backend", pd.Series(dtype=str)).dropna()})
    return "+".join(names) if names else "n/a"


def process_columns(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs`` with the training-process columns filled where absent (a run is its own process)."""
    out = runs.copy()
    for col, fallback in (("process_wall_s", "train_wall_s"), ("process_cpu_s", "train_cpu_s"),
                          ("process_peak_rss_mb", "train_peak_rss_mb")):
        src = out[fallback].astype(float)
        out[col] = out[col].astype(float).fillna(src) if col in out else src
    out["seeds_per_process"] = (out["seeds_per_process"].astype(float).fillna(1.0) if "seeds_per_process" in out
                                else 1.0)
    if "backend" not in out:
        out["backend"] = np.nan
    return out


def training_cost(runs: pd.DataFrame, conds: StudyConditions | None = None) -> pd.DataFrame:
    """Per strength x condition: median, min, max of wall [min], CPU [min], peak RSS [MB], steps, and
    of the training process (seeds trained together, its wall [min] and peak RSS [MB])."""
    runs = process_columns(runs)
    rows = []
    conds = conds or present(runs)
    for s in conds.strongest_first:
        for c in conds.labels:
            part = cell(runs, c, s)
            row: dict[str, float | int | str] = {"strength": s, "condition": c, "n": int(len(part)),
                                                 "backend": backend_names(part)}
            for name, col, scale in (("wall_min", "train_wall_s", 1 / 60), ("cpu_min", "train_cpu_s", 1 / 60),
                                     ("rss_mb", "train_peak_rss_mb", 1.0), ("steps", "train_steps", 1.0),
                                     ("seeds", "seeds_per_process", 1.0), ("pwall_min", "process_wall_s", 1 / 60),
                                     ("prss_mb", "process_peak_rss_mb", 1.0)):
                med, lo, hi, _ = stats.median_range(part[col].to_numpy(float) * scale)
                row.update({f"{name}_median": med, f"{name}_min": lo, f"{name}_max": hi})
            rows.append(row)
    return pd.DataFrame(rows)


def wall_per_paper_run_min(part: pd.DataFrame) -> np.ndarray:
    """Each run's training wall time scaled to the paper's 100 000 steps [min]."""
    steps = part["train_steps"].to_numpy(float)
    wall = part["train_wall_s"].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = wall / 60.0 * paper.TOTAL_TIMESTEPS.number / steps
    return np.where(steps > 0, out, np.nan)


def her_only(df: pd.DataFrame) -> pd.DataFrame:
    """Rows of the conditions trained with HER (every one the table holds)."""
    return df[df["condition"].isin(present(df).her)]


def no_her_only(df: pd.DataFrame) -> pd.DataFrame:
    """Rows of the conditions trained without HER (every one the table holds)."""
    return df[df["condition"].isin(present(df).no_her)]


def nactive_pooled(nactive: pd.DataFrame) -> pd.Series:
    """Fraction of time steps with n = 0..6 active muscles, counts pooled over HER conditions x strengths."""
    h = her_only(nactive)
    counts = h.groupby("n_active")["count"].sum().reindex(range(7), fill_value=0).astype(float)
    total = counts.sum()
    return counts / total if total > 0 else counts * math.nan


@dataclass(frozen=True)
class CoactivationPooled:
    """The coactivation quantities the paper states, pooled over HER conditions x strengths (fractions)."""

    extreme_fraction: float
    n_commands: int
    mode: int | None
    exactly_3: float
    more_than_3: float


def coactivation_pooled(extremes: pd.DataFrame, nactive: pd.DataFrame) -> CoactivationPooled:
    """Extreme-command share, mode of the number of coactive muscles, shares of exactly 3 and of > 3."""
    frac, n_cmd = extremes_pooled(extremes)
    dist = nactive_pooled(nactive)
    if not (bool(np.isfinite(dist.to_numpy(float)).all()) and float(dist.sum()) > 0):
        return CoactivationPooled(frac, n_cmd, None, math.nan, math.nan)
    return CoactivationPooled(frac, n_cmd, int(dist.idxmax()), float(dist.loc[3]), float(dist.loc[4:].sum()))


def extremes_pooled(extremes: pd.DataFrame) -> tuple[float, int]:
    """(fraction of commands < 5 % or > 95 %, n commands), pooled over HER conditions x strengths."""
    h = her_only(extremes)
    h = h[h["muscle"] == "all"]
    n = h["n_commands"].astype(float)
    total = float(n.sum())
    if total <= 0:
        return (math.nan, 0)
    return (float((h["frac_extreme"].astype(float) * n).sum() / total), int(total))
