"""What this reproduction finds: one verdict per headline conclusion of the paper, with the test behind it.

Eight conclusions (§III-V of the paper), each judged on one study's tables:

1. HER raises the fraction of controllers trained (Table I) — the "trained" comparisons of
   :mod:`armrepro.report.comparisons` (Fisher, Holm across the family);
2. HER raises the final success (Figs 3A/4A) — the "final success" comparisons (Mann-Whitney, Holm);
3. HER learns faster, plateauing at 20-30 min (§III.B-C) — the "plateau" comparisons (bootstrap, Holm);
4. failed controllers end nearly motionless with outputs near 0 (§IV.A) — the claims table's behaviour rows;
5. HER reaches take about 0.3 s (§III.B-C, §IV.C) — the claims table's final time-to-target rows with HER;
6. commands are all-or-nothing (80 %) with 3 coactive muscles (§III.D) — the claims table's coactivation rows;
7. HER beats no HER on small targets (§III.E-F) — Mann-Whitney of HER against no HER (pooled over algorithms)
   at every radius of at least 1.25 cm ("all but the smallest"), Holm across radii and strengths;
8. extra training rescues borderline controllers but not failed ones (§IV.A) — the extra-training rows.

A comparison's verdict is holds / contradicted / not shown (:mod:`armrepro.report.comparisons`); a claims-table
row's "agrees" counts as holds and "differs" as contradicted. A finding's verdict over its cells is
:func:`armrepro.report.comparisons.summarise`: holds (every cell), partly (some), contradicted (none, some
contradicted), not shown (none either way), n/a (no data). Every number is computed from the tables.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from armrepro.report import claims as C
from armrepro.report import comparisons as K
from armrepro.report import paper, stats
from armrepro.report.conditions import of_study
from armrepro.report.inputs import ReportInputs
from armrepro.report.tables import markdown, num, pct, pval

SMALL_RADIUS_MIN_M = paper.TARGET_RADII_CM[-2] / 100.0  # 1.25 cm: "all but the smallest"


@dataclass(frozen=True)
class Finding:
    """One headline conclusion: the paper's words, our verdict, the evidence per cell, and the test."""

    key: str
    claim: str
    source: str
    verdict: str
    evidence: str
    test: str


@dataclass(frozen=True)
class _Context:
    claims: list[C.Claim]
    comparisons: list[K.Comparison]
    inp: ReportInputs


def _claim_verdict(v: str) -> str:
    return {C.AGREES: K.HOLDS, C.DIFFERS: K.CONTRADICTED}.get(v, K.NA)


def _claims_starting(ctx: _Context, *prefixes: str) -> list[C.Claim]:
    return [c for c in ctx.claims if c.claim.startswith(prefixes)]


def _comparison_finding(ctx: _Context, metric: str) -> tuple[str, str]:
    cs = [c for c in ctx.comparisons if c.metric == metric]
    if not cs:
        return K.NA, "no runs"
    digits = 1 if metric == "plateau" else 2
    ev = "; ".join(f"{c.where}: {c.her} vs {c.no_her}, {c.effect:+.{digits}f} (Holm p {pval(c.p_holm)}) "
                   f"{c.verdict}" if math.isfinite(c.effect) else f"{c.where}: n/a" for c in cs)
    return K.summarise([c.verdict for c in cs]), ev


def _trained(ctx: _Context) -> tuple[str, str]:
    return _comparison_finding(ctx, "trained")


def _success(ctx: _Context) -> tuple[str, str]:
    return _comparison_finding(ctx, "final success")


def _faster(ctx: _Context) -> tuple[str, str]:
    verdict, ev = _comparison_finding(ctx, "plateau")
    rows = _claims_starting(ctx, "plateau time with HER")
    agree = sum(c.verdict == C.AGREES for c in rows)
    return verdict, ev + (f". HER plateau within 5 min of the paper's: {agree} of {len(rows)} cells" if rows else "")


def _claim_cells(rows: Sequence[C.Claim], label: Callable[[C.Claim], str]) -> tuple[str, str]:
    if not rows:
        return K.NA, "no data"
    verdict = K.summarise([_claim_verdict(c.verdict) for c in rows])
    return verdict, "; ".join(f"{label(c)}: {c.ours} ({c.verdict})" for c in rows)


def _inner(text: str) -> str:
    """The text inside a claim's last parentheses: 'x (DDPG-HER, 100 %)' -> 'DDPG-HER, 100 %'."""
    return text[text.rfind("(") + 1:].rstrip(")") if text.endswith(")") else text


def _failed(ctx: _Context) -> tuple[str, str]:
    rows = _claims_starting(ctx, "failed controllers stay", "failed controllers output")
    names = {"failed controllers stay nearly motionless near the limits of motion": "still",
             "failed controllers output stimulation close to 0": "outputs"}
    return _claim_cells(rows, lambda c: names.get(c.claim, c.claim))


def _time(ctx: _Context) -> tuple[str, str]:
    rows = _claims_starting(ctx, "final time to target with HER")
    if not rows:
        return K.NA, "no data"
    verdict = K.summarise([_claim_verdict(c.verdict) for c in rows])
    return verdict, "; ".join(f"{_inner(c.claim)}: {c.ours.split(' (')[0]} ({c.verdict})" for c in rows) + \
        "; smoothness is not measured"


def _commands(ctx: _Context) -> tuple[str, str]:
    rows = _claims_starting(ctx, "commands below 5 %", "mode of the number of coactive", "time steps with exactly 3")
    short = {"commands below 5 % or above 95 % (HER, pooled)": "below 5 % or above 95 %",
             "mode of the number of coactive muscles (> 10 %)": "mode",
             "time steps with exactly 3 coactive muscles": "exactly 3"}
    if not rows:
        return K.NA, "no data"
    verdict = K.summarise([_claim_verdict(c.verdict) for c in rows])
    return verdict, "; ".join(f"{short.get(c.claim, c.claim)}: {c.ours.split(' (')[0]} vs {c.paper.split(' (')[0]}"
                              f" ({c.verdict})" for c in rows)


def small_target_tests(inp: ReportInputs) -> list[tuple[float, float, float, float, float]]:
    """Per strength and radius >= 1.25 cm: (strength, radius [m], HER median - no-HER median, p, Holm p).

    HER and no-HER runs pooled over the algorithms; two-sided Mann-Whitney U of the runs' success at that
    radius; Holm across every (strength, radius) tested.
    """
    sh = inp.shrink_runs
    study = of_study(inp)
    raw = []
    for s in study.strongest_first:
        at = sh[np.isclose(sh["strength"].astype(float), s)]
        for r in sorted({float(x) for x in at["radius"]}, reverse=True):
            if r < SMALL_RADIUS_MIN_M - 1e-9:
                continue
            here = at[np.isclose(at["radius"].astype(float), r)]
            a = here[here["condition"].isin(study.her)]["fraction_success"].to_numpy(float)
            b = here[here["condition"].isin(study.no_her)]["fraction_success"].to_numpy(float)
            if a.size and b.size:
                raw.append((s, r, float(np.median(a) - np.median(b)), stats.mann_whitney(a, b)))
    adj = stats.holm([x[3] for x in raw])
    return [(s, r, d, p, float(h)) for (s, r, d, p), h in zip(raw, adj)]


def _small(ctx: _Context) -> tuple[str, str]:
    tests = small_target_tests(ctx.inp)
    if not tests:
        return K.NA, "no shrink-target data"
    verdicts = [K.judge(d, h, 1) for _, _, d, _, h in tests]
    parts = []
    for s in of_study(ctx.inp).strongest_first:
        cells = [f"{100 * r:g} cm {d:+.2f} ({v})" for (ss, r, d, _, _), v in zip(tests, verdicts) if ss == s]
        if cells:
            parts.append(f"{pct(s)}: " + ", ".join(cells))
    return K.summarise(verdicts), "HER − no-HER median success: " + "; ".join(parts)


def _extra(ctx: _Context) -> tuple[str, str]:
    rows = _claims_starting(ctx, "extra training:")
    return _claim_cells([c for c in rows if not c.ours.startswith("n/a")],
                        lambda c: "borderline" if "borderline" in c.claim else "failed")


#: key, the paper's conclusion, where it says it, the test, the function
SPECS: tuple[tuple[str, str, str, str, Callable[[_Context], tuple[str, str]]], ...] = (
    ("trained", "HER raises the fraction of controllers trained", "§III.A, Table I",
     "HER − no HER fraction trained per algorithm × force; Fisher exact, Holm over the {n} comparisons", _trained),
    ("success", "HER raises the final success", "§III.B-C, Figs 3A/4A",
     "Hodges-Lehmann shift of final success; Mann-Whitney U, Holm over the {n} comparisons", _success),
    ("faster", "HER learns faster (plateau after 20-30 min)", "§III.B-C",
     "HER − no HER plateau of the median curve; bootstrap p, Holm over the {n} comparisons", _faster),
    ("failed", "failed controllers end nearly motionless, outputs near 0", "§IV.A, Fig 5C",
     "share parked on a joint stop > 50 %; median mean excitation ≤ 0.05", _failed),
    ("time", "HER reaches take about 0.3 s", "§III.B-C, §IV.C",
     "median final time to target with HER within 0.10 s of 0.3 s", _time),
    ("commands", "commands are all-or-nothing (80 %), 3 muscles coactive", "§III.D, Suppl. Figs 1-3",
     "share below 5 % or above 95 % within 0.10 of 0.80; mode = 3; exactly 3 within 0.10 of 0.50", _commands),
    ("small", "HER beats no HER on small targets", "§III.E-F, Figs 6-7",
     "HER − no-HER median success at each radius ≥ 1.25 cm; Mann-Whitney U, Holm over radii × forces", _small),
    ("extra", "extra training rescues borderline controllers, not failed ones", "§IV.A",
     "borderline: median success after ≥ 0.90; failed and still: median gain ≤ 0.10", _extra),
)


def compute(inp: ReportInputs) -> list[Finding]:
    """The eight headline findings of one study (its claims table and HER-vs-no-HER comparisons)."""
    ctx = _Context(C.evaluate_claims(inp), K.compare(inp.eval_runs, inp.eval_curves), inp)
    out = []
    for key, claim, source, test, fn in SPECS:
        verdict, evidence = fn(ctx)
        out.append(Finding(key, claim, source, verdict, evidence, test.replace("{n}", str(len(ctx.comparisons)))))
    return out


def holding_readings(per_reading: dict[str, list[Finding]]) -> dict[str, list[str]]:
    """Finding key -> the names of the readings (studies) under which it holds."""
    out: dict[str, list[str]] = {key: [] for key, *_ in SPECS}
    for name, fs in per_reading.items():
        for f in fs:
            if f.verdict == K.HOLDS:
                out[f.key].append(name)
    return out


def section(findings: list[Finding], per_reading: dict[str, list[Finding]] | None = None,
            study: str = "the main study") -> list[str]:
    """The report's opening section "What this reproduction finds" (markdown lines, at most one screen)."""
    out = ["## What this reproduction finds", "",
           f"One row per headline conclusion of the paper, judged on {study}'s tables by the test named in the row "
           "(verdicts: **holds** in every cell the paper separates, **partly** in some, **contradicted** where "
           "the data go the other way or miss the paper's value, **not shown** where no test is significant). "
           "The detail: the claims table and \"Why our numbers differ\" below.", ""]
    holding = holding_readings(per_reading) if per_reading else {}
    n = len(per_reading or {})
    headers = ["the paper's conclusion", "verdict", "ours, per cell", "test"] + (
        [f"holds under (of {n} readings studies)"] if per_reading else [])
    rows = []
    for f in findings:
        row = [f"{f.claim} ({f.source})", f"**{f.verdict}**", f.evidence, f.test]
        if per_reading:
            names = holding.get(f.key, [])
            row.append(f"{len(names)}: " + ", ".join(f"`{x}`" for x in names) if names else "0")
        rows.append(row)
    out += [markdown(headers, rows, compact=True), ""]
    return out


def brief(findings: list[Finding]) -> list[str]:
    """The verdicts in at most five lines for README.md (grouped by verdict)."""
    order = (K.HOLDS, "partly", K.NOT_SHOWN, K.CONTRADICTED, K.NA)
    lines = []
    for v in order:
        these = [f.claim for f in findings if f.verdict == v]
        if these:
            lines.append(f"- **{v}**: " + "; ".join(these) + ".")
    return lines


__all__ = ["Finding", "SPECS", "brief", "compute", "holding_readings", "section", "small_target_tests"]
