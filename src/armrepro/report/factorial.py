"""The paper-literal model as a 2 x 2 factorial: each literal reading alone, both together, and the baseline.

The two readings that take the paper's text literally are ``euler-single-step`` (§II.A: "forward Euler
approximation, with model states updated every 20 ms") and ``reward-entry`` (§II.B: "When the endpoint
of the arm reached the target region, the agent was given a reward of 1"). Their cells are studies of
the readings study's index (a reading alone: the study of that name, or its whole-grid combination; the
pair: the study of both); the baseline cell is the main study (the same code and reading).

Per condition x strength, on the (strength, seed) pairs all four cells share (the same seeds):

* the interaction of the two readings, the difference in differences (both - Euler) - (entry - baseline),
  per seed and averaged, of the fraction trained and of the final success, with its paired bootstrap
  interval and p (:func:`armrepro.report.stats.bootstrap_p`), Holm over the rows of each metric;
* whether the pair restores a condition the Euler step alone breaks: both against Euler alone and both
  against the baseline (Mann-Whitney U on final success, Holm over the rows).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from armrepro.algorithms import ALGORITHMS, condition_label
from armrepro.report import effects, results, stats
from armrepro.report.conditions import present
from armrepro.report.inputs import ReportInputs
from armrepro.report.tables import NOT_IN_PAPER, interval, markdown, num, paper_count, pct, pval

EULER, ENTRY = "euler-single-step", "reward-entry"
FACTORS = (EULER, ENTRY)
CELL_NAMES = ("baseline (main study)", EULER, ENTRY, "both")
ALPHA = effects.ALPHA
N_BOOT = 4000
RESTORES, PARTLY, NOT_RESTORED, NOT_BROKEN, NOT_MEASURED = (
    "restores", "partly restores", "does not restore", "not broken by the Euler step alone", "not measured")
#: the algorithm whose HER condition the section's opening question is about: the readings study found the Euler
#: step alone breaking DDPG-HER (docs/fidelity.md); a study without that condition opens without the question
HEADLINE_ALGO = "ddpg"


def study_parts(entry: dict[str, Any]) -> frozenset[str]:
    """The readings of one study of the index: from its ``reading=[a,b]`` override (none: the baseline)."""
    for o in entry.get("overrides") or []:
        if str(o).startswith("reading=["):
            return frozenset(p.strip() for p in str(o)[len("reading=["):].rstrip("]").split(",") if p.strip())
    return frozenset()


def find_cells(index: dict[str, Any] | None) -> dict[frozenset[str], dict[str, Any]]:
    """The index entries of the three reading cells, by their set of readings (the largest study of each)."""
    out: dict[frozenset[str], dict[str, Any]] = {}
    wanted = {frozenset([EULER]), frozenset([ENTRY]), frozenset(FACTORS)}
    for st in (index or {}).get("studies", []):
        parts = study_parts(st)
        if parts in wanted and int(st.get("n_runs", 0)) > int(out.get(parts, {}).get("n_runs", -1)):
            out[parts] = st
    return out


@dataclass(frozen=True)
class Interaction:
    """One condition x strength of the factorial."""

    condition: str
    strength: float
    n_seeds: int  # seeds all four cells share
    trained: tuple[str, ...]  # k/n of each cell on its own runs (CELL_NAMES order)
    success: tuple[str, ...]  # median final success of each cell on its own runs
    did_trained: tuple[float, float, float, float]  # estimate, lo, hi, p (shared seeds)
    did_success: tuple[float, float, float, float]
    both_vs_euler: tuple[float, float]  # Hodges-Lehmann shift of final success, Mann-Whitney p (shared seeds)
    both_vs_base: tuple[float, float]
    euler_vs_base: tuple[float, float]


def _keys(df: pd.DataFrame) -> set[tuple[float, int]]:
    return {(round(float(s), 4), int(k)) for s, k in zip(df["strength"], df["seed"])}


def _by_seed(df: pd.DataFrame, column: str) -> dict[int, float]:
    return {int(k): float(v) for k, v in zip(df["seed"], df[column].astype(float))}


def did(base: np.ndarray, a: np.ndarray, b: np.ndarray, ab: np.ndarray, seed: int = 0,
        n_boot: int = N_BOOT) -> tuple[float, float, float, float]:
    """Mean over seeds of (ab - a) - (b - base), per-seed arrays aligned by seed: (estimate, lo, hi, p).

    The 95 % interval is the percentile bootstrap over seeds (a seed's four values resampled together),
    p the two-sided bootstrap p; all nan without a seed.
    """
    x = (np.asarray(ab, float) - np.asarray(a, float)) - (np.asarray(b, float) - np.asarray(base, float))
    if x.size == 0:
        return (math.nan, math.nan, math.nan, math.nan)
    rng = np.random.default_rng(seed)
    draws = x[rng.integers(0, x.size, (n_boot, x.size))].mean(axis=1)
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return (float(x.mean()), float(lo), float(hi), stats.bootstrap_p(draws))


def _shift(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    if a.size == 0 or b.size == 0:
        return (math.nan, math.nan)
    return (stats.hodges_lehmann(a, b), stats.mann_whitney(a, b))


def interactions(cells: Sequence[ReportInputs], seed: int = 0) -> list[Interaction]:
    """One :class:`Interaction` per condition x strength present in the baseline cell (``cells``: CELL_NAMES order)."""
    runs = [c.eval_runs for c in cells]
    out = []
    conds = present(runs[0])
    for s in conds.strongest_first:
        for c in conds.labels:
            parts = [results.cell(r, c, s) for r in runs]
            if parts[0].empty:
                continue
            shared = set.intersection(*(_keys(p) for p in parts)) if all(len(p) for p in parts) else set()
            seeds = sorted(k for _, k in shared)
            tr = [_by_seed(p, "trained") for p in parts]
            fs = [_by_seed(p, "fraction_success") for p in parts]
            t = [np.array([d[k] for k in seeds]) for d in tr]
            f = [np.array([d[k] for k in seeds]) for d in fs]
            out.append(Interaction(
                c, s, len(seeds),
                tuple(f"{int(p['trained'].sum())}/{len(p)}" if len(p) else "—" for p in parts),
                tuple(num(float(np.median(p["fraction_success"].astype(float)))) if len(p) else "—" for p in parts),
                did(*t, seed=seed), did(*f, seed=seed),
                _shift(f[3], f[1]), _shift(f[3], f[0]), _shift(f[1], f[0])))
    return out


def restore_verdict(x: Interaction, p_euler: float, p_both_euler: float, p_both_base: float) -> str:
    """Does the pair restore what the Euler step alone breaks? (Holm-adjusted p of the three comparisons.)"""
    if x.n_seeds == 0:
        return NOT_MEASURED
    broken = p_euler < ALPHA and x.euler_vs_base[0] < 0
    if not broken:
        return NOT_BROKEN
    if not (p_both_euler < ALPHA and x.both_vs_euler[0] > 0):
        return NOT_RESTORED
    below_base = p_both_base < ALPHA and x.both_vs_base[0] < 0
    return PARTLY if below_base else RESTORES


def _holm(values: Sequence[float]) -> list[float]:
    finite = [i for i, v in enumerate(values) if math.isfinite(v)]
    adj = stats.holm([values[i] for i in finite]) if finite else []
    out = [math.nan] * len(values)
    for i, a in zip(finite, adj):
        out[i] = float(a)
    return out


def default_rule(effs: Sequence[effects.Effect]) -> tuple[bool, list[str]]:
    """docs/fidelity.md's first rule for a new default: >= 1 row toward the paper and no HER-learning row away.

    Returns (met, the rows that stop it): the HER-learning rows are final success with HER and the HER cells of
    Table I.
    """
    toward = [e for e in effs if e.move == effects.TOWARD]
    # a row names its condition, "Table I: X-HER, 100 %": the HER labels of every algorithm the registry knows
    her = tuple(f"{condition_label(a, True)}," for a in ALGORITHMS)
    stoppers = [e.row for e in effs if e.move == effects.AWAY and e.kind in ("Table I", "final success")
                and any(h in e.row for h in her)]
    return (bool(toward) and not stoppers, stoppers if toward else ["no row moved toward the paper"] + stoppers)


@dataclass
class Factorial:
    """The factorial's cells, its rows and their Holm-adjusted tests, the restore verdicts and the default rule."""

    cells: list[ReportInputs]  # CELL_NAMES order
    rows: list[Interaction]
    p_euler: list[float]  # Euler alone vs baseline (final success), Holm over the rows
    p_both_euler: list[float]
    p_both_base: list[float]
    p_did_trained: list[float]
    p_did_success: list[float]
    verdicts: list[str]  # restore_verdict per row
    pair_effects: list[effects.Effect]  # the pair against the main study (effects.reading_effects)
    default_met: bool
    default_stoppers: list[str]


def compute(main: ReportInputs, index: dict[str, Any] | None, load: Any, study_dir: Any) -> Factorial | str:
    """The factorial of ``index``'s studies beside ``main``, or why there is none (a one-line reason)."""
    found = find_cells(index)
    both = found.get(frozenset(FACTORS))
    if both is None:
        return (f"Not trained: the pair `{EULER}` + `{ENTRY}` (the paper's text read literally) is trained by "
                f"`sensitivity.combination: [{EULER}, {ENTRY}]` on the profile's whole grid.")
    entries = [None, found.get(frozenset([EULER])), found.get(frozenset([ENTRY])), both]
    missing = [CELL_NAMES[i] for i, e in enumerate(entries) if i and e is None]
    if missing:
        return f"Incomplete: no study of {', '.join(missing)} in the readings study."
    cells = [main] + [load(study_dir(e, index)) for e in entries[1:]]
    rows = interactions(cells)
    p_eb = _holm([x.euler_vs_base[1] for x in rows])
    p_be = _holm([x.both_vs_euler[1] for x in rows])
    p_bb = _holm([x.both_vs_base[1] for x in rows])
    effs = effects.reading_effects(main, cells[3])
    met, stoppers = default_rule(effs)
    return Factorial(cells, rows, p_eb, p_be, p_bb, _holm([x.did_trained[3] for x in rows]),
                     _holm([x.did_success[3] for x in rows]),
                     [restore_verdict(x, a, b, c) for x, a, b, c in zip(rows, p_eb, p_be, p_bb)], effs, met, stoppers)


def section(main: ReportInputs, index: dict[str, Any] | None, load: Any, study_dir: Any) -> list[str]:
    """Markdown lines of "The paper-literal model": the factorial's verdicts, Table I, findings and interaction.

    ``load(path)`` reads a study's tables, ``study_dir(entry, index)`` finds them (armrepro.report.why's).
    """
    from armrepro.report import findings

    out = ["### The paper-literal model: both literal readings, a 2 × 2 factorial", ""]
    fx = compute(main, index, load, study_dir)
    if isinstance(fx, str):
        return out + [fx, ""]
    cells, rows, verdicts = fx.cells, fx.rows, fx.verdicts
    p_eb, p_be, p_dt, p_ds = fx.p_euler, fx.p_both_euler, fx.p_did_trained, fx.p_did_success
    combo_effects, met, stoppers = fx.pair_effects, fx.default_met, fx.default_stoppers
    budgets = [f"{len(c.eval_runs)} runs" for c in cells]
    headline = condition_label(HEADLINE_ALGO, True)
    dh = [(x, v) for x, v in zip(rows, verdicts) if x.condition == headline]
    n_inter = sum(1 for p in [*p_dt, *p_ds] if math.isfinite(p) and p < ALPHA)
    if dh:
        out += [f"**Does the pair restore {headline}, which the Euler step alone breaks?** "
                + "; ".join(f"at {pct(x.strength)}: **{v}** (Euler alone − baseline {num(x.euler_vs_base[0])}, Holm "
                            f"p {pval(p_eb[rows.index(x)])}; both − Euler alone {num(x.both_vs_euler[0])}, Holm p "
                            f"{pval(p_be[rows.index(x)])}; {x.n_seeds} shared seeds)" for x, v in dh) + ".", ""]
    out += [f"**Interaction** (the difference in differences of the two readings is not 0, bootstrap over shared "
            f"seeds, Holm over the {len(rows)} rows of each metric): {n_inter} of {2 * len(rows)} tests.", "",
            "**As the default** (docs/fidelity.md, \"Which reading is the default\"; both readings quote the paper, "
            "so the second rule holds): " + ("the first rule holds: it moves rows toward the paper and no "
                                              "HER-learning row away." if met else
                                              "the first rule stops it: " + "; ".join(stoppers) + "."), "",
            f"Cells: baseline = the main study ({budgets[0]}); `{EULER}` ({budgets[1]}), `{ENTRY}` ({budgets[2]}) "
            f"and both ({budgets[3]}) from the readings study. Tests pair the seeds all four cells share; a "
            "cell's own k/n and median use all its runs.", ""]
    published = {(r.condition, round(float(r.strength), 4)): paper_count(r)
                 for r in results.table_i(main.eval_runs).itertuples(index=False)}
    base_conds = present(main.eval_runs)
    body = [[pct(x.strength), x.condition, *x.trained, published.get((x.condition, round(x.strength, 4)), NOT_IN_PAPER)]
            for x in rows]
    out += ["Table I, trained k/n:", "", markdown(["force", "condition", *CELL_NAMES, "paper"], body), ""]
    body = [[pct(x.strength), x.condition, *x.success,
             f"{num(x.did_trained[0])} {interval(*x.did_trained[1:3])}, p {pval(pt)}",
             f"{num(x.did_success[0])} {interval(*x.did_success[1:3])}, p {pval(ps)}", v]
            for x, pt, ps, v in zip(rows, p_dt, p_ds, [v if base_conds.is_her(x.condition) else "—"
                                                       for x, v in zip(rows, verdicts)])]
    out += ["Median final success per cell; the interaction (both − Euler alone) − (entry − baseline) of the fraction "
            "trained and of the mean final success over shared seeds, 95 % bootstrap interval, Holm p; and, for the HER "
            "conditions (where the paper's controllers learn), whether the pair restores what the Euler step alone "
            "breaks:", "",
            markdown(["force", "condition", *CELL_NAMES, "interaction, trained", "interaction, final success",
                      "the pair"], body, compact=True), ""]
    keys = [k for k, *_ in findings.SPECS]
    fbody = []
    for name, inp in zip(CELL_NAMES, cells):
        fs = {f.key: f.verdict for f in findings.compute(inp)}
        fbody.append([name] + [fs.get(k, "n/a") for k in keys])
    out += ["The headline findings in each cell (columns: the findings of \"What this reproduction finds\"):", "",
            markdown(["cell"] + keys, fbody), ""]
    toward = [e.row for e in combo_effects if e.move == effects.TOWARD]
    away = [e.row for e in combo_effects if e.move == effects.AWAY]
    out += [f"Against the main study's runs of the same seeds, the pair moves {len(toward)} of {len(combo_effects)} "
            f"tested rows toward the paper ({'; '.join(toward) or 'none'}) and {len(away)} away "
            f"({'; '.join(away) or 'none'}).", ""]
    return out


__all__ = ["CELL_NAMES", "FACTORS", "Factorial", "Interaction", "compute", "default_rule", "did", "find_cells",
           "interactions",
           "restore_verdict", "section", "study_parts"]
