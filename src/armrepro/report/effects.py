"""What each reading *moves*: its difference from the baseline of the same budget, with an interval and a test.

A reading's rows are set against the baseline's runs of the same seeds and strengths (the sensitivity stage
trains the baseline on every reading's budget, seeds 0 .. n-1). Rows with a test per run:

* **Table I** (per condition x strength): difference of the fractions trained, Newcombe's 95 % interval,
  two-sided Fisher exact test; the paper's value is Table I's fraction;
* **final success** (per condition x strength): Hodges-Lehmann shift of the runs' final success, bootstrap
  95 % interval, two-sided Mann-Whitney U; the paper's value is ≈ 1.0 with HER and ≈ 0.10 without;
* **final time to target** (per HER condition x strength): the same on the runs' median time to target;
  the paper's value is ≈ 0.3 s.

p values are Holm-adjusted within a reading (across its rows). A reading **moves** a row only when its Holm p
is below 0.05; the move is *toward* the paper when the reading's value lies nearer the paper's than the
baseline's does, *away* otherwise. The pooled rows (coactivation shares, the failure mode) have no test: their
time steps are not independent, so they are not judged here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from armrepro.report import paper, results, stats
from armrepro.report.conditions import present
from armrepro.report.inputs import ReportInputs
from armrepro.report.tables import interval, num, pct, pval

ALPHA = 0.05
TOWARD, AWAY, NOT_MOVED = "toward", "away", "not moved"


@dataclass(frozen=True)
class Effect:
    """One row of one reading against its baseline."""

    row: str  # short label, e.g. "Table I: DDPG-HER, 100 %"
    kind: str  # "Table I" | "final success" | "time to target"
    baseline: str  # the baseline's value, formatted
    reading: str  # the reading's value, formatted
    effect: float  # reading minus baseline
    lo: float
    hi: float
    p: float
    p_holm: float
    move: str  # TOWARD / AWAY / NOT_MOVED (or "n/a")
    agrees: bool | None  # does the reading's own value agree with the paper (the claims' rule)?

    def effect_text(self) -> str:
        """'+0.25 [0.05, 0.45], Holm p 0.012'."""
        if not math.isfinite(self.effect):
            return "n/a"
        d = 2
        return f"{self.effect:+.{d}f} {interval(self.lo, self.hi, d)}, Holm p {pval(self.p_holm)}"


def keys_of(inp: ReportInputs) -> set[tuple[float, int]]:
    """The (strength, seed) pairs of a study's evaluated runs."""
    r = inp.eval_runs
    return {(round(float(s), 4), int(k)) for s, k in zip(r["strength"], r["seed"])}


def restrict_runs(df: pd.DataFrame, keys: set[tuple[float, int]]) -> pd.DataFrame:
    """Rows of ``df`` whose (strength, seed) is in ``keys``."""
    if df.empty:
        return df
    pairs = [(round(float(s), 4), int(k)) in keys for s, k in zip(df["strength"], df["seed"])]
    return df[np.asarray(pairs, dtype=bool)]


def _toward(reading: float, base: float, target: float | None) -> str:
    if target is None:  # a condition the paper does not have: moved, but toward nothing
        return "n/a"
    return TOWARD if abs(reading - target) < abs(base - target) else AWAY


def _target(pv: paper.PaperValue | None) -> float | None:
    return None if pv is None else pv.number


def _raw(base: pd.DataFrame, read: pd.DataFrame, seed: int = 0) -> list[dict]:
    """Every testable row of a reading (``read``) against its baseline (``base``), before Holm."""
    from armrepro.report import claims as C  # the claims' agreement rules (claims imports this module's peers)

    out = []
    conds = present(base, read)
    for s in conds.strongest_first:
        for c in conds.labels:
            b, r = results.cell(base, c, s), results.cell(read, c, s)
            if b.empty or r.empty:
                continue
            where = f"{c}, {pct(s)}"
            kb, nb, kr, nr = int(b["trained"].sum()), len(b), int(r["trained"].sum()), len(r)
            lo, hi = stats.proportion_difference_interval(kr, nr, kb, nb)
            target = paper.table_i_fraction(c, s)
            wl, wh = stats.wilson_interval(kr, nr)
            out.append(dict(row=f"Table I: {where}", kind="Table I", baseline=f"{kb}/{nb}", reading=f"{kr}/{nr}",
                            effect=kr / nr - kb / nb, lo=lo, hi=hi, p=stats.fisher_exact(kr, nr, kb, nb)[1],
                            target=target, value_r=kr / nr, value_b=kb / nb,
                            agrees=None if target is None else C.fraction_inside(target, wl, wh)))
            xs, xb = r["fraction_success"].to_numpy(float), b["fraction_success"].to_numpy(float)
            her = conds.is_her(c)
            target = _target(paper.final_success(c, her))
            mr, mb = float(np.median(xs)), float(np.median(xb))
            lo, hi = stats.shift_interval(xs, xb, seed=seed)
            ok = None if target is None else C.success_her_ok(mr) if her else C.success_no_her_ok(mr)
            out.append(dict(row=f"final success: {where}", kind="final success", baseline=f"median {num(mb)}",
                            reading=f"median {num(mr)}", effect=stats.hodges_lehmann(xs, xb), lo=lo, hi=hi,
                            p=stats.mann_whitney(xs, xb), target=target, value_r=mr, value_b=mb, agrees=ok))
            if her:
                ts, tb = r["ttt_median"].to_numpy(float), b["ttt_median"].to_numpy(float)
                ts, tb = ts[np.isfinite(ts)], tb[np.isfinite(tb)]
                if ts.size and tb.size:
                    mr, mb = float(np.median(ts)), float(np.median(tb))
                    lo, hi = stats.shift_interval(ts, tb, seed=seed)
                    out.append(dict(row=f"time to target: {where}", kind="time to target",
                                    baseline=f"{num(mb)} s", reading=f"{num(mr)} s",
                                    effect=stats.hodges_lehmann(ts, tb), lo=lo, hi=hi, p=stats.mann_whitney(ts, tb),
                                    target=_target(paper.final_time_to_target(c)), value_r=mr, value_b=mb,
                                    agrees=C.time_to_target_ok(mr) if paper.studied(c) else None))
    return out


def reading_effects(baseline: ReportInputs, reading: ReportInputs, seed: int = 0) -> list[Effect]:
    """The testable rows of ``reading`` against ``baseline``'s runs of the same seeds and strengths, Holm within it."""
    keys = keys_of(reading)
    base = restrict_runs(baseline.eval_runs, keys)
    raw = _raw(base, reading.eval_runs, seed)
    adj = stats.holm([x["p"] for x in raw])
    out = []
    for x, ph in zip(raw, adj):
        ph = float(ph)
        if not (math.isfinite(x["effect"]) and math.isfinite(ph)):
            move = "n/a"
        elif ph < ALPHA and x["effect"] != 0:
            move = _toward(x["value_r"], x["value_b"], x["target"])
        else:
            move = NOT_MOVED
        out.append(Effect(x["row"], x["kind"], x["baseline"], x["reading"], float(x["effect"]), float(x["lo"]),
                          float(x["hi"]), float(x["p"]), ph, move, x["agrees"]))
    return out


def ranking(per_reading: dict[str, list[Effect]]) -> pd.DataFrame:
    """Per reading: rows moved toward the paper, away from it, rows tested; most toward (then fewest away) first."""
    rows = []
    for name, effs in per_reading.items():
        toward = [e.row for e in effs if e.move == TOWARD]
        away = [e.row for e in effs if e.move == AWAY]
        rows.append({"reading": name, "toward": len(toward), "away": len(away), "tested": len(effs),
                     "moved toward": "; ".join(toward) or "—", "moved away": "; ".join(away) or "—"})
    df = pd.DataFrame(rows, columns=["reading", "toward", "away", "tested", "moved toward", "moved away"])
    return df.sort_values(["toward", "away"], ascending=[False, True], kind="stable").reset_index(drop=True)


def matrix(per_reading: dict[str, list[Effect]]) -> tuple[list[str], list[str], np.ndarray, np.ndarray]:
    """(rows, readings, move codes, agreement codes) for the heatmap.

    Move: +1 toward the paper, -1 away, 0 not moved, nan not measured. Agreement: 1 agrees, 0 differs, nan n/a.
    """
    readings = list(per_reading)
    rows = list(dict.fromkeys(e.row for effs in per_reading.values() for e in effs))
    moves = np.full((len(rows), len(readings)), np.nan)
    agree = np.full((len(rows), len(readings)), np.nan)
    code = {TOWARD: 1.0, AWAY: -1.0, NOT_MOVED: 0.0}
    for j, name in enumerate(readings):
        for e in per_reading[name]:
            i = rows.index(e.row)
            moves[i, j] = code.get(e.move, np.nan)
            agree[i, j] = np.nan if e.agrees is None else float(bool(e.agrees))
    return rows, readings, moves, agree


def detail_rows(effs: Sequence[Effect]) -> list[list[str]]:
    """The rows of one reading's detail table (6 columns): row, baseline, reading, effect, move, paper."""
    return [[e.row, e.baseline, e.reading, e.effect_text(), f"**{e.move}**" if e.move in (TOWARD, AWAY) else e.move,
             {True: "agrees", False: "differs", None: "n/a"}[e.agrees]] for e in effs]


__all__ = ["ALPHA", "AWAY", "Effect", "NOT_MOVED", "TOWARD", "detail_rows", "keys_of", "matrix", "ranking",
           "reading_effects", "restrict_runs"]
