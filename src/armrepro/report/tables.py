"""Markdown tables of the report: number formatting and one function per table (strings only)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import pandas as pd
from tabulate import tabulate

from armrepro.report import paper
from armrepro.report.conditions import present

NA = "n/a"
NOT_IN_PAPER = "—"  # the paper column of a condition or strength the paper does not have


def _bad(x: Any) -> bool:
    return x is None or (isinstance(x, float) and not math.isfinite(x))


def num(x: Any, digits: int = 2, unit: str = "") -> str:
    """A number with fixed decimals (and unit), or 'n/a' for None/NaN/inf."""
    if _bad(x):
        return NA
    return f"{float(x):.{digits}f}" + (f" {unit}" if unit else "")


def pval(p: Any) -> str:
    """A p-value: 3 decimals, or 2 significant digits below 0.001; 'n/a' when undefined."""
    if _bad(p):
        return NA
    p = float(p)
    return f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


def interval(lo: Any, hi: Any, digits: int = 2) -> str:
    """'[lo, hi]' or 'n/a'."""
    if _bad(lo) or _bad(hi):
        return NA
    return f"[{float(lo):.{digits}f}, {float(hi):.{digits}f}]"


def pct(strength: float) -> str:
    """Strength fraction as percent of able-bodied muscle force, e.g. '100 %'."""
    return f"{100 * float(strength):g} %"


def markdown(headers: Sequence[str], rows: Sequence[Sequence[Any]], compact: bool = False) -> str:
    """A GitHub pipe table of strings (no number re-parsing; '|' inside a cell is escaped).

    ``compact``: cells are not padded to their column's width (the same table when rendered; a wide table of
    long cells stays a fraction of the size)."""
    body = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    if compact:
        head = [str(h).replace("|", "\\|") for h in headers]
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(":---" for _ in head) + "|"]
        return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in body])
    return tabulate(body, headers=list(headers), tablefmt="pipe", disable_numparse=True, stralign="left")


def paper_count(r: Any) -> str:
    """A Table I row's paper count: '30/32', or '—' for a cell the paper does not have."""
    return NOT_IN_PAPER if _bad(r.paper) or _bad(r.paper_k) else f"{int(r.paper_k)}/{int(r.paper_n)}"


def paper_fraction(r: Any) -> str:
    """A Table I row's paper cell: '0.94 (30/32)', or '—' for a cell the paper does not have."""
    count = paper_count(r)
    return NOT_IN_PAPER if count == NOT_IN_PAPER else f"{float(r.paper):.2f} ({count})"


def vs_paper(p: Any, r: Any) -> str:
    """A p-value against the paper, or '—' when the paper lacks the cell."""
    return NOT_IN_PAPER if paper_count(r) == NOT_IN_PAPER else pval(p)


def table_i(df: pd.DataFrame) -> str:
    """Table I, long form: one row per strength x condition."""
    rows = []
    for r in df.itertuples(index=False):
        ours = f"{r.k}/{r.n} = {num(r.fraction)}" if r.n else NA
        rows.append([pct(r.strength), r.condition, ours, interval(r.ci_lo, r.ci_hi), paper_fraction(r),
                     vs_paper(r.p_vs_paper, r)])
    return markdown(["force", "condition", "ours: trained k/n", "ours: 95 % Wilson CI",
                     f"paper ({paper.TABLE_I_SOURCE}; k/32 derived)", "Fisher p, ours vs paper"], rows)


def table_i_grid(df: pd.DataFrame) -> str:
    """Table I in the paper's layout: strengths as rows, conditions as columns, 'ours (paper)'."""
    rows = []
    conds = present(df)
    for s in conds.strengths:
        row = [f"{100 * s:.1f}"]
        for c in conds.labels:
            r = df[(df["strength"] == s) & (df["condition"] == c)].iloc[0]
            theirs = NOT_IN_PAPER if _bad(r["paper"]) else format(r["paper"], ".2f")
            row.append(f"{num(r['fraction'])} (paper {theirs})")
        rows.append(row)
    return markdown(["Maximum muscle force (%)", *conds.labels], rows)


def table_i_start_sensitivity(df: pd.DataFrame) -> str:
    """Table I without successes at t = 0: one row per strength x condition."""
    rows = [[pct(r.strength), r.condition, f"{r.k}/{r.n}", f"{r.reaches_ok_at_start} of {r.reaches_ok}",
             str(r.k_start_only), f"{r.k_moving}/{r.n} = {num(r.k_moving / r.n) if r.n else NA}",
             paper_fraction(r), vs_paper(r.p_vs_paper, r)] for r in df.itertuples(index=False)]
    return markdown(["force", "condition", "trained (Table I)", "successful reaches at t = 0",
                     "runs trained only by those", "trained without them", "paper", "Fisher p vs paper"], rows)


def her_tests(df: pd.DataFrame) -> str:
    """Fisher exact test HER vs no HER per algorithm and strength (ours and on the paper's counts)."""
    rows = [[pct(r.strength), r.algo, f"{r.k_no_her}/{r.n_no_her}", f"{r.k_her}/{r.n_her}",
             "inf" if isinstance(r.odds_ratio, float) and math.isinf(r.odds_ratio) else num(r.odds_ratio),
             pval(r.p), NOT_IN_PAPER if _bad(r.paper_p) else pval(r.paper_p)]
            for r in df.itertuples(index=False)]
    return markdown(["force", "algorithm", "ours: trained without HER", "ours: trained with HER",
                     "odds ratio (HER / no HER)", "Fisher p (ours)", "Fisher p (paper's Table I counts)"],
                    rows)


def paper_text(pv: paper.PaperValue | None, fmt: str = "{:g}") -> str:
    """A paper value as printed in a table, or '—' when the paper has none for the row."""
    return NOT_IN_PAPER if pv is None else pv.text(fmt)


def final_summary(df: pd.DataFrame, strength: float, her: Sequence[str]) -> str:
    """Final success, time to target and plateau per condition at one strength, paper beside (``her``: HER labels)."""
    rows = []
    for r in df[df["strength"] == strength].itertuples(index=False):
        is_her = r.condition in her
        p_succ = paper.final_success(r.condition, is_her)
        pl = paper.plateau(r.condition, strength, is_her)
        succ = f"{num(r.success_median)} {interval(r.success_q25, r.success_q75)}" if r.n else NA
        ttt = (f"{num(r.ttt_median)} {interval(r.ttt_q25, r.ttt_q75)} ({r.n_ttt}/{r.n} runs with a value)"
               if r.n_ttt else (f"{NA} (0/{r.n} runs with a value)" if r.n else NA))
        rows.append([r.condition, str(r.n), succ, paper_text(p_succ, "{:.2f}"), ttt,
                     paper_text(paper.final_time_to_target(r.condition), "{:.1f}"), num(r.plateau_min, 1),
                     paper_text(pl), num(r.last_min, 1)])
    return markdown(["condition", "runs", "ours: final success, median [IQR]", "paper: final success",
                     "ours: final time to target [s], median [IQR]", "paper: time to target",
                     "ours: plateau [min]", "paper: plateau", "ours: training length [min]"], rows)


def her_curve_tests(df: pd.DataFrame, strength: float) -> str:
    """Mann-Whitney p-values HER vs no HER on the final evaluation at one strength."""
    rows = [[r.algo, pval(r.p_success), pval(r.p_ttt)]
            for r in df[df["strength"] == strength].itertuples(index=False)]
    return markdown(["algorithm", "Mann-Whitney p, final success (HER vs no HER)",
                     "Mann-Whitney p, final time to target"], rows)


def shrink_summary(df: pd.DataFrame, strength: float, conditions: Sequence[str]) -> str:
    """Per condition (``conditions``, the study's) x radius: median [IQR] success and median time to target."""
    part = df[df["strength"] == strength]
    if part.empty:
        return "_No shrink-target data for this strength (n/a)._"
    radii = sorted(part["radius"].unique(), reverse=True)
    rows = []
    for c in conditions:
        row = [c]
        for rad in radii:
            m = part[(part["condition"] == c) & (part["radius"] == rad)]
            if m.empty:
                row.append(NA)
                continue
            r = m.iloc[0]
            row.append(f"{num(r['success_median'])} {interval(r['success_q25'], r['success_q75'])}; "
                       f"{num(r['ttt_median'])} s")
        rows.append(row)
    heads = [f"{100 * rad:g} cm: success [IQR]; time to target" for rad in radii]
    return markdown(["condition", *heads], rows)


def training_cost(df: pd.DataFrame) -> str:
    """Training cost per condition: median [min-max] of wall, CPU, peak memory, steps."""
    def mr(r: Any, name: str, digits: int) -> str:
        med, lo, hi = getattr(r, f"{name}_median"), getattr(r, f"{name}_min"), getattr(r, f"{name}_max")
        return f"{num(med, digits)} [{num(lo, digits)}-{num(hi, digits)}]" if not _bad(med) else NA

    rows = [[pct(r.strength), r.condition, str(r.n), r.backend, mr(r, "steps", 0), mr(r, "wall_min", 2),
             mr(r, "cpu_min", 2), mr(r, "rss_mb", 0), mr(r, "seeds", 0), mr(r, "pwall_min", 1), mr(r, "prss_mb", 0)]
            for r in df.itertuples(index=False)]
    return markdown(["force", "condition", "runs", "backend", "training steps", "wall [min] per run",
                     "CPU [min] per run", "peak RSS [MB] per run", "seeds per process", "process wall [min]",
                     "process peak RSS [MB]"], rows)


def claims(rows: Sequence[Any]) -> str:
    """The claims table: claim, paper value (with source), ours, agreement rule, verdict."""
    return markdown(["claim", "paper", "ours", "agreement rule", "verdict"],
                    [[c.claim, c.paper, c.ours, c.rule, f"**{c.verdict}**"] for c in rows])
