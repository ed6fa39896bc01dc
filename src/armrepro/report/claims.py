"""The paper's textual claims checked against this project's data, each with an explicit rule.

Verdicts: "agrees", "differs", or "n/a (not enough data)". Tolerances (absolute unless stated):

* final success with HER "almost 100 %": our median final success >= 0.90;
* final success without HER "about 10 %": |ours - 0.10| <= 0.10;
* final time to target "around 0.3 s": |ours - 0.3 s| <= 0.10 s;
* plateau time (first simulated minute at which the median success curve reaches 95 % of its
  final value): |ours - paper| <= 5 min (the paper's evaluation interval); n/a when our training
  is shorter than the paper's plateau time, or the final median success is 0;
* fractions of controllers trained (95 % with HER, 52 % without): the paper's value lies in our
  95 % Wilson interval;
* coactivation: mode == 3; fractions (80 % extreme commands, 50 % exactly 3, 38 % more than 3
  active muscles): |ours - paper| <= 0.10, pooled over DDPG-HER and TD3-HER at both strengths;
* shrinking targets: >= 95 % of trained HER controllers acquire a 5.0 cm target; the HER median
  success drops by <= 0.10 from 7.5 to 5.0 cm; the HER median exceeds the no-HER median at every
  radius >= 1.25 cm ("all but the smallest");
* cost (TD3-HER, the paper's most expensive algorithm; hardware differs, so a factor 2 is allowed):
  wall time scaled to the paper's 100 000 steps <= 2 x 6 min; peak memory <= 2 x 500 MB; CPU
  cores busy (CPU time / wall time) <= 2 x 0.8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from armrepro.report import paper, results, stats
from armrepro.report.inputs import ReportInputs
from armrepro.report.tables import interval, num, pct

AGREES, DIFFERS, NA = "agrees", "differs", "n/a (not enough data)"

SUCCESS_HER_MIN = 0.90
SUCCESS_NO_HER_TOL = 0.10
TTT_TOL_S = 0.10
PLATEAU_TOL_MIN = 5.0
FRACTION_TOL = 0.10
SHRINK_ACQUIRE_MIN = 0.95
SHRINK_DROP_MAX = 0.10
COST_FACTOR = 2.0


@dataclass(frozen=True)
class Claim:
    """One row of the claims table (all strings, ready to print)."""

    claim: str
    paper: str
    ours: str
    rule: str
    verdict: str


def verdict(ok: bool | None) -> str:
    """'agrees' / 'differs' / 'n/a (not enough data)' for True / False / None."""
    return NA if ok is None else (AGREES if ok else DIFFERS)


def _within(x: float, target: float, tol: float) -> bool | None:
    return None if not math.isfinite(x) else abs(x - target) <= tol + 1e-12


def _final_claims(inp: ReportInputs) -> list[Claim]:
    fs = results.final_summary(inp.eval_runs, inp.eval_curves)
    out: list[Claim] = []
    low = paper.FINAL_SUCCESS_NO_HER.number
    for r in fs.itertuples(index=False):
        where = f"{r.condition}, {pct(r.strength)}"
        ours = f"{num(r.success_median)} (median of {r.n} runs)" if r.n else "no runs"
        if r.condition.endswith("-HER"):
            ok = None if not math.isfinite(r.success_median) else r.success_median >= SUCCESS_HER_MIN - 1e-12
            out.append(Claim(f"final success with HER ({where})", paper.FINAL_SUCCESS_HER.label("{:.2f}"),
                             ours, f"median >= {SUCCESS_HER_MIN:.2f}", verdict(ok)))
        else:
            out.append(Claim(f"final success without HER ({where})",
                             paper.FINAL_SUCCESS_NO_HER.label("{:.2f}"), ours,
                             f"|median - {low:.2f}| <= {SUCCESS_NO_HER_TOL:.2f}",
                             verdict(_within(r.success_median, low, SUCCESS_NO_HER_TOL))))
    for r in fs[fs["condition"].isin(results.HER_CONDITIONS)].itertuples(index=False):
        where = f"{r.condition}, {pct(r.strength)}"
        ours = (f"{num(r.ttt_median)} s (median over the {r.n_ttt} of {r.n} runs with a value)"
                if r.n_ttt else "no run with a successful reach")
        target = paper.FINAL_TIME_TO_TARGET_S.number
        out.append(Claim(f"final time to target with HER ({where})",
                         paper.FINAL_TIME_TO_TARGET_S.label("{:.1f}"), ours,
                         f"|median - {target:g} s| <= {TTT_TOL_S:.2f} s",
                         verdict(_within(r.ttt_median, target, TTT_TOL_S))))
    for r in fs[fs["condition"].isin(results.HER_CONDITIONS)].itertuples(index=False):
        pv = paper.PLATEAU_MINUTES[(r.condition, r.strength)]
        target = pv.number
        ok: bool | None
        if not math.isfinite(r.last_min):
            ok, ours = None, "n/a (no learning curve)"
        elif not math.isfinite(r.plateau_min):
            ok, ours = None, "n/a (the median curve ends at 0)"
        elif r.last_min < target - 1e-9:
            ok = None
            ours = (f"{num(r.plateau_min, 1)} min (training ended at {num(r.last_min, 1)} min, before the "
                    "paper's plateau)")
        else:
            ok = abs(r.plateau_min - target) <= PLATEAU_TOL_MIN + 1e-9
            ours = f"{num(r.plateau_min, 1)} min"
        out.append(Claim(f"plateau time with HER ({r.condition}, {pct(r.strength)})", pv.label("{:g}"), ours,
                         f"|ours - paper| <= {PLATEAU_TOL_MIN:g} min; n/a if our training is shorter than "
                         "the paper's plateau time or the curve ends at 0", verdict(ok)))
    return out


def _trained_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    runs = inp.eval_runs
    for label, conds, pv in (("with HER", results.HER_CONDITIONS, paper.TRAINED_HER),
                             ("without HER", results.NO_HER_CONDITIONS, paper.TRAINED_NO_HER)):
        part = runs[runs["condition"].isin(conds)]
        k, n = int(part["trained"].sum()), int(len(part))
        lo, hi = stats.wilson_interval(k, n)
        ok = None if n == 0 else bool(lo - 1e-12 <= pv.number <= hi + 1e-12)
        ours = f"{k}/{n} = {num(k / n)} {interval(lo, hi)}" if n else "no runs"
        out.append(Claim(f"controllers successfully trained {label} (both strengths)", pv.label("{:.2f}"),
                         ours, "paper value inside our 95 % Wilson CI", verdict(ok)))
    return out


def _coactivation_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    frac, n_cmd = results.extremes_pooled(inp.coact_extremes)
    ef, e3, m3 = paper.EXTREME_FRACTION, paper.COACTIVATION_EXACTLY_3, paper.COACTIVATION_MORE_THAN_3
    out.append(Claim("commands below 5 % or above 95 % (HER, pooled)", paper.EXTREME_FRACTION.label("{:.2f}"),
                     f"{num(frac)} of {n_cmd} commands" if n_cmd else "no controller passed the > 90 % rule",
                     f"|ours - {ef.number:.2f}| <= {FRACTION_TOL:.2f}",
                     verdict(_within(frac, ef.number, FRACTION_TOL))))
    dist = results.nactive_pooled(inp.coact_nactive)
    have = bool(np.isfinite(dist.to_numpy(float)).all()) and float(dist.sum()) > 0
    h = results.her_only(inp.coact_nactive)
    modes = []
    for (c, s), g in h.groupby(["condition", "strength"], sort=True):
        if g["count"].sum() > 0:
            top = g.sort_values(["count", "n_active"], ascending=[False, True]).iloc[0]
            modes.append(f"{c} {pct(s)}: {int(top['n_active'])}")
    mode = int(dist.idxmax()) if have else None
    out.append(Claim("mode of the number of coactive muscles (> 10 %)", paper.COACTIVATION_MODE.label("{:d}"),
                     (f"{mode} (pooled; " + ", ".join(modes) + ")") if have else "no data",
                     f"pooled mode == {paper.COACTIVATION_MODE.value}",
                     verdict(None if mode is None else mode == paper.COACTIVATION_MODE.value)))
    exactly = float(dist.loc[3]) if have else math.nan
    more = float(dist.loc[4:].sum()) if have else math.nan
    out.append(Claim("time steps with exactly 3 coactive muscles",
                     paper.COACTIVATION_EXACTLY_3.label("{:.2f}"), num(exactly) if have else "no data",
                     f"|ours - {e3.number:.2f}| <= {FRACTION_TOL:.2f}",
                     verdict(_within(exactly, e3.number, FRACTION_TOL))))
    out.append(Claim("time steps with more than 3 coactive muscles",
                     paper.COACTIVATION_MORE_THAN_3.label("{:.2f}"), num(more) if have else "no data",
                     f"|ours - {m3.number:.2f}| <= {FRACTION_TOL:.2f}",
                     verdict(_within(more, m3.number, FRACTION_TOL))))
    return out


def _shrink_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    sh = inp.shrink_runs
    r_train, r_next = (r / 100.0 for r in paper.TARGET_RADII_CM[:2])  # 7.5 and 5.0 cm [m]
    r_min_checked = paper.TARGET_RADII_CM[-2] / 100.0  # "all but the smallest": >= 1.25 cm [m]
    keys = ["algo", "her", "strength", "seed"]
    trained = inp.eval_runs[keys + ["trained"]]
    merged = sh.merge(trained, on=keys, how="left")
    summ = results.shrink_summary(sh)
    for s in results.FIGURE_STRENGTHS:
        her = merged[merged["condition"].isin(results.HER_CONDITIONS) & np.isclose(merged["strength"], s)
                     & merged["trained"].eq(True) & np.isclose(merged["radius"], r_next)]
        n = len(her)
        k = int((her["fraction_success"].astype(float) > 0).sum())
        ok = None if n == 0 else k / n >= SHRINK_ACQUIRE_MIN - 1e-12
        out.append(Claim(f"trained HER controllers acquire 5.0 cm targets ({pct(s)})",
                         paper.HER_ACQUIRE_5CM.label("{:.2f}"), f"{k}/{n}" if n else "no data",
                         f">= {SHRINK_ACQUIRE_MIN:.2f} of them acquire >= 1 target", verdict(ok)))

        def med(conds: tuple[str, ...], radius: float) -> float:
            rows = sh[sh["condition"].isin(conds) & np.isclose(sh["strength"], s)
                      & np.isclose(sh["radius"], radius)]
            return stats.quartiles(rows["fraction_success"].to_numpy(float))[1]

        m75, m50 = med(results.HER_CONDITIONS, r_train), med(results.HER_CONDITIONS, r_next)
        drop = m75 - m50
        out.append(Claim(f"HER success from 7.5 to 5.0 cm ({pct(s)})", paper.LITTLE_DECREASE_5CM.label(),
                         f"{num(m75)} -> {num(m50)} (drop {num(drop)})" if math.isfinite(drop) else "no data",
                         f"median drop <= {SHRINK_DROP_MAX:.2f}",
                         verdict(None if not math.isfinite(drop) else drop <= SHRINK_DROP_MAX + 1e-12)))
        at_s = summ.loc[np.isclose(summ["strength"], s), "radius"]
        radii = sorted({float(r) for r in at_s if r >= r_min_checked - 1e-9}, reverse=True)
        wins, checked = [], 0
        for rad in radii:
            a, b = med(results.HER_CONDITIONS, rad), med(results.NO_HER_CONDITIONS, rad)
            if math.isfinite(a) and math.isfinite(b):
                checked += 1
                wins.append(a > b)
        ok2 = None if checked == 0 else all(wins)
        out.append(Claim(f"HER beats no HER on small targets ({pct(s)})",
                         paper.HER_BETTER_EXCEPT_SMALLEST.label(),
                         f"HER median higher at {sum(wins)}/{checked} radii >= 1.25 cm" if checked
                         else "no data",
                         "HER median > no-HER median at every radius >= 1.25 cm", verdict(ok2)))
    return out


def _cost_claims(inp: ReportInputs) -> list[Claim]:
    part = results.process_columns(inp.eval_runs[inp.eval_runs["condition"] == "TD3-HER"])
    wall = stats.median_range(results.wall_per_paper_run_min(part))[0]
    rss = stats.median_range(part["process_peak_rss_mb"].to_numpy(float))[0]  # a batched process holds K seeds
    with np.errstate(divide="ignore", invalid="ignore"):
        cores_each = part["train_cpu_s"].to_numpy(float) / part["train_wall_s"].to_numpy(float)
    cores = stats.median_range(cores_each)[0]
    out = []
    for name, pv, ours, unit, digits in (
            ("training wall time per run (TD3-HER, scaled to 100 000 steps)", paper.TRAIN_WALL_MINUTES, wall,
             "min", 1),
            ("peak memory of a training process (TD3-HER; batched: one process trains all seeds of a "
             "condition)", paper.TRAIN_MEMORY_MB, rss, "MB", 0),
            ("CPU cores busy during training (TD3-HER)", paper.TRAIN_CPU_CORES, cores, "cores", 2)):
        limit = COST_FACTOR * pv.number
        ok = None if not math.isfinite(ours) else ours <= limit + 1e-12
        out.append(Claim(name, pv.label("{:g}"), f"{num(ours, digits)} {unit} (median of {len(part)} runs)"
                         if math.isfinite(ours) else "no data", f"ours <= {COST_FACTOR:g} x paper "
                         f"(= {limit:g} {unit}; other hardware)", verdict(ok)))
    return out


def evaluate_claims(inp: ReportInputs) -> list[Claim]:
    """Every textual claim of the paper with our value, the agreement rule and the verdict."""
    return (_trained_claims(inp) + _final_claims(inp) + _coactivation_claims(inp) + _shrink_claims(inp)
            + _cost_claims(inp))


def summary_counts(claims: list[Claim]) -> pd.Series:
    """Number of claims per verdict (agrees, differs, n/a)."""
    return pd.Series([c.verdict for c in claims]).value_counts().reindex([AGREES, DIFFERS, NA], fill_value=0)
