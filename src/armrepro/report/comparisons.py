"""HER against no HER, tested as the paper compares them: per algorithm x strength, on the fraction of
controllers trained, the final success and the plateau time, with Holm's correction across the family.

The paper's conclusions are comparisons (§III.A-C, §V: "Controllers trained using HER are more likely to
learn to control the arm model within the specified training time, they learn more quickly, and they
produce better control"). Each comparison here is HER minus no HER for one algorithm at one strength:

* **trained**: difference of the fractions trained (Table I), Newcombe's hybrid score 95 % interval,
  two-sided Fisher exact test; the paper's direction is "HER higher";
* **final success**: Hodges-Lehmann shift of the runs' final success, percentile-bootstrap 95 % interval,
  two-sided Mann-Whitney U; the paper's direction is "HER higher";
* **plateau**: the plateau time of HER's median success curve minus no HER's (simulated minutes; a median
  curve that ends at 0 never plateaus and is censored one evaluation interval after the training's end),
  percentile-bootstrap 95 % interval over runs and a two-sided bootstrap p; the paper's direction is "HER
  earlier" (§III.B-C: HER "plateaued" after 20-30 min, no HER "did not complete training").

The family is every comparison computed (3 metrics x 2 algorithms x 2 strengths in the paper's grid); p
values are Holm-adjusted across it. A comparison *holds* when its Holm p < 0.05 and its sign is the
paper's, is *contradicted* when its Holm p < 0.05 and its sign is the opposite, and is *not shown*
otherwise (no significant difference at this number of seeds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from armrepro.report import paper, results, stats
from armrepro.report.conditions import Pair, present
from armrepro.report.tables import NOT_IN_PAPER, interval, num, pct, pval

ALPHA = 0.05
HOLDS, CONTRADICTED, NOT_SHOWN, NA = "holds", "contradicted", "not shown", "n/a"
METRICS: tuple[str, ...] = ("trained", "final success", "plateau")
#: the sign of HER - no HER that the paper claims, per metric
PAPER_SIGN: dict[str, int] = {"trained": 1, "final success": 1, "plateau": -1}
TESTS: dict[str, str] = {
    "trained": "difference of fractions, Newcombe 95 % CI, Fisher exact",
    "final success": "Hodges-Lehmann shift, bootstrap 95 % CI, Mann-Whitney U",
    "plateau": "difference of median-curve plateaus [min], bootstrap 95 % CI and p",
}


@dataclass(frozen=True)
class Comparison:
    """One HER-vs-no-HER comparison: values, effect (HER minus no HER) with its interval, p, Holm p, verdict."""

    algo: str  # the algorithm's label, e.g. "DDPG"
    strength: float  # fraction of able-bodied F_max
    metric: str  # one of METRICS
    her: str  # HER's value, formatted
    no_her: str  # no HER's value, formatted
    paper_her: str
    paper_no_her: str
    effect: float
    lo: float
    hi: float
    p: float
    p_holm: float
    verdict: str  # HOLDS / CONTRADICTED / NOT_SHOWN / NA

    @property
    def where(self) -> str:
        """'DDPG, 100 %'."""
        return f"{self.algo}, {pct(self.strength)}"

    def effect_text(self) -> str:
        """'-0.22 [-0.39, -0.06], p 0.011 (Holm 0.090)'."""
        digits = 1 if self.metric == "plateau" else 2
        unit = " min" if self.metric == "plateau" else ""
        if not math.isfinite(self.effect):
            return "n/a"
        return (f"{self.effect:+.{digits}f}{unit} {interval(self.lo, self.hi, digits)}, p {pval(self.p)} "
                f"(Holm {pval(self.p_holm)})")


def judge(effect: float, p_holm: float, sign: int) -> str:
    """HOLDS / CONTRADICTED / NOT_SHOWN for an effect whose claimed sign is ``sign`` (+1 or -1); NA when undefined."""
    if not (math.isfinite(effect) and math.isfinite(p_holm)):
        return NA
    if p_holm >= ALPHA or effect == 0:
        return NOT_SHOWN
    return HOLDS if (effect > 0) == (sign > 0) else CONTRADICTED


def _success_matrix(curves: pd.DataFrame, condition: str, strength: float) -> tuple[list[float], np.ndarray]:
    part = results.cell(curves, condition, strength)
    if part.empty:
        return [], np.empty((0, 0))
    part = part.assign(sim_minutes=part["sim_minutes"].astype(float).round(6))
    m = part.pivot_table(index="seed", columns="sim_minutes", values="fraction_success", aggfunc="mean")
    return [float(c) for c in m.columns], m.to_numpy(float)


def _paper_text(pv: paper.PaperValue | None, fmt: str) -> str:
    return NOT_IN_PAPER if pv is None else pv.text(fmt)


def _raw(runs: pd.DataFrame, curves: pd.DataFrame, pair: Pair, strength: float, metric: str,
         seed: int) -> tuple[str, str, str, str, float, float, float, float]:
    """(her, no_her, paper_her, paper_no_her, effect, lo, hi, p) before Holm; '—' for what the paper lacks."""
    her_c, no_c = pair.her, pair.no_her
    nan = math.nan
    if metric == "trained":
        h, n = results.cell(runs, her_c, strength), results.cell(runs, no_c, strength)
        k1, n1, k0, n0 = int(h["trained"].sum()), len(h), int(n["trained"].sum()), len(n)
        pk1, pk0 = paper.table_i_count(her_c, strength), paper.table_i_count(no_c, strength)
        pn = int(paper.SEEDS_PER_CONDITION.number)
        ph, pn0 = (NOT_IN_PAPER if k is None else f"{k}/{pn}" for k in (pk1, pk0))
        if not (n1 and n0):
            return ("no runs", "no runs", ph, pn0, nan, nan, nan, nan)
        lo, hi = stats.proportion_difference_interval(k1, n1, k0, n0)
        return (f"{k1}/{n1}", f"{k0}/{n0}", ph, pn0, k1 / n1 - k0 / n0, lo, hi, stats.fisher_exact(k1, n1, k0, n0)[1])
    if metric == "final success":
        a = results.cell(runs, her_c, strength)["fraction_success"].to_numpy(float)
        b = results.cell(runs, no_c, strength)["fraction_success"].to_numpy(float)
        ph = _paper_text(paper.final_success(her_c, True), "{:.1f}")
        pn0 = _paper_text(paper.final_success(no_c, False), "{:.2f}")
        if not (a.size and b.size):
            return ("no runs", "no runs", ph, pn0, nan, nan, nan, nan)
        lo, hi = stats.shift_interval(a, b, seed=seed)
        return (f"median {num(float(np.median(a)))}", f"median {num(float(np.median(b)))}", ph, pn0,
                stats.hodges_lehmann(a, b), lo, hi, stats.mann_whitney(a, b))
    # plateau
    ta, a = _success_matrix(curves, her_c, strength)
    tb, b = _success_matrix(curves, no_c, strength)
    ph = _paper_text(paper.plateau(her_c, strength, True), "{:g}")
    pn0 = str(paper.NO_HER_PLATEAU.value) if paper.studied(no_c) else NOT_IN_PAPER
    if not (a.size and b.size) or ta != tb or len(ta) < 2:
        return ("no curve", "no curve", ph, pn0, nan, nan, nan, nan)
    step = ta[-1] - ta[-2]
    censor = ta[-1] + step
    est, lo, hi, p = stats.plateau_difference(ta, a, b, censor_at=censor, seed=seed)

    def one(mat: np.ndarray) -> str:
        with np.errstate(all="ignore"):
            t = stats.plateau_time(ta, np.nanmedian(mat, axis=0))
        return f"{num(t, 1)} min" if math.isfinite(t) else f"none by {num(ta[-1], 1)} min"

    return (one(a), one(b), ph, pn0, est, lo, hi, p)


def compare(runs: pd.DataFrame, curves: pd.DataFrame, seed: int = 0) -> list[Comparison]:
    """Every HER-vs-no-HER comparison of METRICS with data, per algorithm pair and strength of the runs (strongest
    first), Holm-adjusted across them."""
    raw = []
    conds = present(runs)
    for metric in METRICS:
        for s in conds.strongest_first:
            for pair in conds.pairs:
                if results.cell(runs, pair.no_her, s).empty and results.cell(runs, pair.her, s).empty:
                    continue
                raw.append((pair.label, s, metric, _raw(runs, curves, pair, s, metric, seed)))
    adj = stats.holm([r[3][7] for r in raw])
    out = []
    for (algo, s, metric, v), ph in zip(raw, adj):
        out.append(Comparison(algo, s, metric, v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], float(ph),
                              judge(v[4], float(ph), PAPER_SIGN[metric])))
    return out


def summarise(cells: list[str]) -> str:
    """One verdict over several: holds (all hold), partly (some), contradicted (none hold, some contradicted),
    not shown (none hold, none contradicted), n/a (no cell with data)."""
    real = [c for c in cells if c != NA]
    if not real:
        return NA
    if all(c == HOLDS for c in real):
        return HOLDS
    if any(c == HOLDS for c in real):
        return "partly"
    return CONTRADICTED if any(c == CONTRADICTED for c in real) else NOT_SHOWN


def table(comparisons: list[Comparison]) -> tuple[list[str], list[list[str]]]:
    """Headers and rows of the comparisons table (7 columns)."""
    headers = ["metric", "algorithm, force", "HER (paper)", "no HER (paper)", "HER − no HER [95 % CI], p (Holm)",
               "test", "verdict"]
    rows = [[c.metric, c.where, f"{c.her} ({c.paper_her})", f"{c.no_her} ({c.paper_no_her})", c.effect_text(),
             TESTS[c.metric], f"**{c.verdict}**"] for c in comparisons]
    return headers, rows


__all__ = ["ALPHA", "CONTRADICTED", "Comparison", "HOLDS", "METRICS", "NA", "NOT_SHOWN", "PAPER_SIGN", "TESTS",
           "compare", "judge", "summarise", "table"]
