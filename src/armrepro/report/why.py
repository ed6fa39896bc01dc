"""Report section "Why our numbers differ": each measured reading beside the baseline, claim by claim.

The sensitivity stage (:mod:`armrepro.stages.sensitivity`) trains the baseline and every reading
with the same budget and evaluates them with the main study's stages; its ``index.json`` lists
the studies. For each study this module computes the quantities behind the claims that differ
and behind every Table I cell, each with a 95 % interval, and the verdict against the paper by
the rules of :mod:`armrepro.report.claims` (the same tolerances):

* Table I cell: trained k/n with its Wilson interval; agrees when the paper's fraction is inside;
* final success (median over runs) with the distribution-free interval of the median
  (:func:`armrepro.report.stats.median_interval`): HER >= 0.90, without HER |median - 0.10| <= 0.10;
* final time to target with HER (median over runs with a value): |median - 0.3 s| <= 0.10 s;
* plateau time with HER: |ours - paper| <= 5 min (no interval: one median curve);
* commands below 5 % or above 95 % (pooled over HER controllers above 90 % success), the mode of the
  number of coactive muscles and the share of steps with exactly 3 (no interval: pooled steps are
  not independent), over all steps and over the movement only (an evaluation reading: the steps of a
  successful reach up to its time to target);
* failure mode: the share of untrained controllers (no target acquired) that hold the hand still,
  parked on a joint stop or motionless (behaviour stage), with its Wilson interval; agrees at >= 0.5
  ("tended to remain nearly motionless near the limits of motion").

* every other claim of the claims table, with its value and verdict as that table computes them
  (intervals where the claim has one), so that each claim that differs is measured against every reading.

A reading *explains* a row when the baseline differs there and the reading agrees; what it *costs*
is the rows where the baseline agrees and the reading differs.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from armrepro.analysis import behaviour
from armrepro.report import claims, paper, results, stats
from armrepro.report import inputs
from armrepro.report.conditions import of_study
from armrepro.report.inputs import ReportInputs
from armrepro.report.tables import NOT_IN_PAPER, interval, markdown, num, paper_count, pct

INDEX_FILE = "index.json"
INDEX_DIR_KEY = "_read_from"  # set by read_index: the directory the index file was read from
#: claims of the claims table that this section reports in detail, with intervals (rows above); every
#: other claim gets a row of its own, the claims table's value and verdict
DETAILED_CLAIMS = ("final success with HER", "final success without HER", "final time to target with HER",
                   "plateau time with HER", "commands below 5 % or above 95 %", "mode of the number of coactive",
                   "time steps with exactly 3")
STILL_LABELS = (behaviour.PARKED, behaviour.MOTIONLESS)
FAILED_STILL_MIN = 0.5


@dataclass(frozen=True)
class Cell:
    """One study's value for one row: text with interval, and the verdict."""

    text: str
    verdict: str


@dataclass
class StudyResult:
    """One column: a study's name, its number of runs and its cells by row label."""

    name: str
    n_runs: int
    cells: dict[str, Cell] = field(default_factory=dict)
    inputs: ReportInputs | None = None  # the study's tables (None for hand-made columns)


@functools.lru_cache(maxsize=64)
def _load_cached(study: str) -> ReportInputs:
    return inputs.load(Path(study))


def load_study(study: Path) -> ReportInputs:
    """The tables of one sensitivity study (the main study's stages: :func:`armrepro.report.inputs.load`).

    Cached by path within a process: the report, its findings and the readings' effects read each study once.
    """
    return _load_cached(str(Path(study).resolve()))


def study_dir(st: dict[str, Any], index: dict[str, Any]) -> Path:
    """Where one study of ``index`` lives: its recorded directory (the stage's outputs), else the directory
    named after it beside the index file (the published layout, ``results/<profile>/sensitivity/<name>/``)."""
    recorded = Path(st["study"])
    if (recorded / "eval").is_dir() or not index.get(INDEX_DIR_KEY):
        return recorded
    return Path(index[INDEX_DIR_KEY]) / str(st["name"])


def _median_cell(values: np.ndarray, ok: bool | None, digits: int = 2, unit: str = "") -> Cell:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return Cell("no data", claims.NA)
    lo, hi = stats.median_interval(v)
    return Cell(f"{num(float(np.median(v)), digits)}{unit} {interval(lo, hi, digits)} (n={v.size})",
                claims.verdict(ok))


def _coactivation_cells(extremes: pd.DataFrame, nactive: pd.DataFrame, window: str) -> dict[str, Cell]:
    """The coactivation rows (extreme commands, mode, exactly 3) from one window's tables."""
    co = results.coactivation_pooled(extremes, nactive)
    ef, e3, pm = paper.EXTREME_FRACTION.number, paper.COACTIVATION_EXACTLY_3.number, paper.COACTIVATION_MODE.value
    no_data = Cell("no data", claims.NA)
    return {
        f"commands < 5 % or > 95 %, HER pooled{window} (paper {ef:.2f})":
            Cell(f"{num(co.extreme_fraction)} ({co.n_commands} commands)",
                 claims.verdict(claims.extremes_ok(co.extreme_fraction)))
            if co.n_commands else Cell("no controller > 90 %", claims.NA),
        f"mode of coactive muscles{window} (paper {pm})":
            Cell(str(co.mode), claims.verdict(claims.mode_ok(co.mode))) if co.mode is not None else no_data,
        f"steps with exactly 3 coactive{window} (paper {e3:.2f})":
            Cell(num(co.exactly_3), claims.verdict(claims.exactly_3_ok(co.exactly_3))) if co.mode is not None
            else no_data,
    }


def strengths_of(inp: ReportInputs) -> list[float]:
    """The muscle strengths (fractions of F_max) of a study's evaluated runs, highest first."""
    return sorted({round(float(s), 6) for s in inp.eval_runs["strength"]}, reverse=True)


def restrict(inp: ReportInputs, strengths: Sequence[float]) -> ReportInputs:
    """``inp`` with only its rows at ``strengths`` (fractions of F_max), in every table that has a strength column."""
    keep = [round(float(s), 6) for s in strengths]
    changes = {f.name: v[v["strength"].astype(float).round(6).isin(keep)]
               for f in dataclasses.fields(inp)
               if isinstance(v := getattr(inp, f.name), pd.DataFrame) and "strength" in v.columns}
    return dataclasses.replace(inp, **changes)


def _pooled_cells(inp: ReportInputs, where: str) -> dict[str, Cell]:
    """The rows pooled over a study's runs (coactivation, failure mode), for the runs of ``inp``; ``where`` ends each label."""
    out = _coactivation_cells(inp.coact_extremes, inp.coact_nactive, where)
    if len(inp.coact_nactive_move):
        out.update(_coactivation_cells(inp.coact_extremes_move, inp.coact_nactive_move, ", movement only" + where))
    b = inp.behav_runs
    if len(b):
        failed = b[b["fraction_success"].astype(float) <= 0]
        k, n = int(failed["label"].isin(STILL_LABELS).sum()), int(len(failed))
        lo, hi = stats.wilson_interval(k, n)
        out[f"untrained controllers holding the hand still{where} (paper: \"nearly motionless\")"] = (
            Cell(f"{k}/{n} {interval(lo, hi)}", claims.verdict(k / n >= FAILED_STILL_MIN - 1e-12)) if n
            else Cell("no untrained controller", claims.NA))
    return out


def study_cells(inp: ReportInputs) -> dict[str, Cell]:
    """Every row this module reports for one study, by row label (rows without runs are left out)."""
    out: dict[str, Cell] = {}
    runs = inp.eval_runs
    for r in results.table_i(runs).itertuples(index=False):
        if r.n == 0:
            continue
        known = paper_count(r) != NOT_IN_PAPER
        out[f"Table I: {r.condition}, {pct(r.strength)} (paper {paper_count(r)})"] = Cell(
            f"{r.k}/{r.n} {interval(r.ci_lo, r.ci_hi)}",
            claims.verdict(claims.fraction_inside(r.paper, r.ci_lo, r.ci_hi) if known else None))
    her_paper = paper.FINAL_SUCCESS_HER.text("{:.1f}")
    no_her_paper = paper.FINAL_SUCCESS_NO_HER.text("{:.2f}")
    ttt_paper = paper.FINAL_TIME_TO_TARGET_S.text("{:.1f}")
    study = of_study(inp)
    fs = results.final_summary(runs, inp.eval_curves, study)
    her = study.her
    for r in fs.itertuples(index=False):
        if r.n == 0:
            continue
        part = results.cell(runs, r.condition, r.strength)
        succ = part["fraction_success"].to_numpy(float)
        where = f"{r.condition}, {pct(r.strength)}"
        studied = paper.studied(r.condition)

        def judged(ok: bool | None) -> bool | None:
            return ok if studied else None  # a condition the paper did not train: n/a

        if r.condition in her:
            out[f"final success with HER: {where} (paper {her_paper if studied else NOT_IN_PAPER})"] = _median_cell(
                succ, judged(claims.success_her_ok(r.success_median)))
            out[f"final time to target: {where} (paper {ttt_paper if studied else NOT_IN_PAPER})"] = _median_cell(
                part["ttt_median"].to_numpy(float), judged(claims.time_to_target_ok(r.ttt_median)), unit=" s")
            pv = paper.plateau(r.condition, r.strength, True)
            ok = None if pv is None else claims.plateau_ok(r.plateau_min, r.last_min, pv.number)
            label = f"{pv.number:g} min" if pv is not None else NOT_IN_PAPER
            out[f"plateau time: {where} (paper {label})"] = (
                Cell(f"{num(r.plateau_min, 1)} min", claims.verdict(ok)) if ok is not None else Cell("n/a", claims.NA))
        else:
            out[f"final success without HER: {where} (paper {no_her_paper if studied else NOT_IN_PAPER})"] = (
                _median_cell(succ, judged(claims.success_no_her_ok(r.success_median))))
    for strength in strengths_of(inp):  # pooled rows per strength: studies with other strengths stay comparable
        out.update(_pooled_cells(restrict(inp, [strength]), f", {pct(strength)}"))
    for c in claims.evaluate_claims(inp):
        if not c.claim.startswith(DETAILED_CLAIMS):
            out[f"claim: {c.claim} ({c.paper.removeprefix('paper: ')})"] = Cell(c.ours, c.verdict)
    return out


def study_budget(overrides: Sequence[str], parts: Sequence[dict[str, Any]] | None = None) -> str:
    """A study's budget from its overrides: ``seed=range(0,16)``, ``strength=0.5,1.0`` -> "16 seeds at 50 %, 100 %";
    a study joined from stage runs of other seeds (``parts``, armrepro.publish.study_join) names each: "16 seeds at 100 %
    and 8 seeds at 50 %"."""
    from armrepro.publish.study_join import budget

    if parts and len({budget(p.get("overrides"))[0] for p in parts}) > 1:
        return " and ".join(study_budget(p.get("overrides") or []) for p in parts)
    seeds, strengths, _ = budget(overrides)
    if seeds is None and strengths is None:
        return "the profile's whole grid"
    where = ", ".join(pct(x) for x in sorted(strengths)) if strengths else "every strength"
    return f"{f'{seeds} seeds' if seeds else 'every seed'} at {where}"


def read_index(path: Path) -> dict[str, Any] | None:
    """The sensitivity stage's index.json, or None when absent or unreadable."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(data, dict):
        return None
    data[INDEX_DIR_KEY] = str(Path(path).parent)
    return data


def compute(main: ReportInputs, index: dict[str, Any]) -> list[StudyResult]:
    """The main study's column, then one per study of the index (baseline first)."""
    cols = [StudyResult(f"main study ({len(main.eval_runs)} runs)", len(main.eval_runs), study_cells(main), main)]
    for st in index.get("studies", []):
        inp = load_study(study_dir(st, index))
        cols.append(StudyResult(str(st["name"]), len(inp.eval_runs), study_cells(inp), inp))
    return cols


def _cells_at(c: StudyResult, strengths: Sequence[float]) -> dict[str, Cell]:
    """A column's cells over its runs at ``strengths`` only (its own cells when it has just those, or no inputs)."""
    if c.inputs is None or not strengths or strengths_of(c.inputs) == list(strengths):
        return c.cells
    return study_cells(restrict(c.inputs, strengths))


def short_row(row: str) -> str:
    """A row's label without its final parenthesised paper value and quote: "claim: X (0.52 (§III.A))" -> "claim: X"."""
    if not row.endswith(")"):
        return row
    depth = 0
    for i in range(len(row) - 1, -1, -1):
        depth += {")": 1, "(": -1}.get(row[i], 0)
        if depth == 0:
            return row[:i].rstrip() or row
    return row  # unbalanced: keep it whole


def explanations(cols: Sequence[StudyResult], baseline: str = "baseline") -> list[str]:
    """For each row where the baseline differs: the readings that agree there, and what each costs elsewhere
    (the rows a reading loses, by their short label: the table above gives the paper's value and quote).

    A reading is compared with the baseline's runs at its own strengths (the baseline covers every budget).
    """
    base = next((c for c in cols if c.name == baseline), None)
    if base is None:
        return []
    readings = [c for c in cols if c.name not in (baseline,) and not c.name.startswith("main study")]
    like: dict[tuple[float, ...], dict[str, Cell]] = {}  # the baseline's cells at each reading's strengths
    base_for: dict[str, dict[str, Cell]] = {}
    for r in readings:
        ss = tuple(strengths_of(r.inputs)) if r.inputs is not None else ()
        if ss not in like:
            like[ss] = _cells_at(base, ss)
        base_for[r.name] = like[ss]
    na = Cell("", claims.NA)
    lines = []
    for row, cell_ in base.cells.items():
        if cell_.verdict != claims.DIFFERS:
            continue
        fixes = []
        for r in readings:
            b = base_for[r.name]
            if b.get(row, na).verdict == claims.DIFFERS and r.cells.get(row, na).verdict == claims.AGREES:
                costs = [short_row(k) for k, v in b.items()
                         if v.verdict == claims.AGREES and r.cells.get(k, na).verdict == claims.DIFFERS]
                fixes.append(f"  - `{r.name}`: {r.cells[row].text}" + (f"; but it breaks: {'; '.join(costs)}" if costs
                                                                         else "; no agreeing row lost"))
        lines.append(f"- **{short_row(row)}**: baseline {cell_.text}. "
                     + ("Brought into agreement by:" if fixes else "No measured reading brings it into agreement."))
        lines += fixes
    return lines


def common_strengths(cols: Sequence[StudyResult]) -> list[float]:
    """The strengths every sensitivity study (the main study left out) has runs at, highest first; [] if none known."""
    sets = [set(strengths_of(c.inputs)) for c in cols if not c.name.startswith("main study") and c.inputs is not None]
    return sorted(set.intersection(*sets), reverse=True) if sets else []


def ranking(cols: Sequence[StudyResult]) -> pd.DataFrame:
    """Agreeing / differing rows per sensitivity study (the main study left out), most agreements first.

    Like is compared with like: when the studies' strengths differ (a larger budget for some readings), every
    study is counted on its runs at the strengths all of them have (:func:`common_strengths`).
    """
    common = common_strengths(cols)
    rows = []
    for c in cols:
        if c.name.startswith("main study"):
            continue
        v = [x.verdict for x in _cells_at(c, common).values()]
        rows.append({"study": c.name, "agrees": v.count(claims.AGREES), "differs": v.count(claims.DIFFERS),
                     "n/a": v.count(claims.NA), "runs": c.n_runs})
    return pd.DataFrame(rows).sort_values(["agrees", "differs"], ascending=[False, True], kind="stable")


NOT_AVAILABLE = ("Not available: the sensitivity stage did not run (params.yaml `sensitivity.n-seeds: 0`, the quick "
                 "default). `dvc exp run -S profile=paper -S sensitivity.n-seeds=8` trains every reading of "
                 "`conf/reading/` beside a baseline of the same budget; this section then shows which reading moves "
                 "which number. A readings study run on its own and published beside this report "
                 "(`python -m armrepro.publish --sensitivity-only`) is `sensitivity/why.md` in the directory of the "
                 "published report (`results/<profile>/`), with the same table and this study as its main column.")
HEATMAP = "readings_effects.png"
MAX_STUDY_COLUMNS = 8  # values tables are split so that no table is wider than 1 + this many columns


def reading_legend(name: str) -> str:
    """One line on what a reading changes and the sentence of the paper it reads, from its config's header.

    A combination (``a+b``, or the stage's ``combination a+b``) names its parts.
    """
    from importlib import resources

    core = name.removeprefix("combination ").strip()
    if "+" in core:
        return "together: " + " + ".join(f"`{p}`" for p in core.split("+"))
    try:
        text = (resources.files("armrepro.conf") / "reading" / f"{core}.yaml").read_text()
    except (FileNotFoundError, OSError):
        return "(no config found)"
    words = " ".join(ln.lstrip("#").strip() for ln in text.splitlines()
                     if ln.startswith("#") and "@package" not in ln)
    for lead in (f'Reading "{core}":', f'Reading "{core}".', f'Reading "{core}"'):
        words = words.removeprefix(lead).strip()
    cut = words.find(". ", 200)
    return words if cut < 0 or len(words) <= 320 else words[:cut + 1]


def baseline_check(main: ReportInputs, base: StudyResult | None) -> str:
    """Whether the readings study's baseline runs equal the main study's of the same seeds (final evaluation)."""
    if base is None or base.inputs is None:
        return "The readings study has no baseline of its own: every reading is set against the main study's runs."
    from armrepro.report import effects

    b = base.inputs.eval_runs
    m = effects.restrict_runs(main.eval_runs, effects.keys_of(base.inputs))
    keys = ["condition", "strength", "seed"]
    j = b.merge(m, on=keys, suffixes=("_b", "_m"))
    same = ((j["fraction_success_b"].astype(float) == j["fraction_success_m"].astype(float))
            & ((j["ttt_median_b"].astype(float) == j["ttt_median_m"].astype(float))
               | (j["ttt_median_b"].isna() & j["ttt_median_m"].isna())))
    return (f"The readings study's `baseline` ({len(b)} runs) and the main study agree run for run on all {len(j)} "
            "runs they share (final success and time to target), so each reading is set against the main study's "
            "runs of its own seeds and strengths." if len(j) == len(b) and bool(same.all()) else
            f"The readings study's `baseline` differs from the main study on {int((~same).sum())} of the {len(j)} "
            "runs they share: each reading is still set against the main study's runs of its own seeds.")


def _readings(cols: Sequence[StudyResult]) -> list[StudyResult]:
    return [c for c in cols if not c.name.startswith("main study") and c.name != "baseline" and c.inputs is not None]


def section(main: ReportInputs, index: dict[str, Any] | None, figures_dir: Path | None = None,
            doc_dir: Path | None = None, dpi: int = 110, detail: bool = True,
            heading: str = "## Why our numbers differ: the readings measured") -> list[str]:
    """The markdown lines of the section (a note when the sensitivity stage did not run).

    Opens with the heatmap of what each reading moves (written into ``figures_dir``, linked from ``doc_dir``;
    left out without them), then one line per reading, the verdicts, and with ``detail`` every row of every
    reading (tables of at most 1 + MAX_STUDY_COLUMNS columns).
    """
    from armrepro.report import effects, factorial, figures, findings

    out = [heading, ""]
    if not index or not index.get("studies"):
        return out + [NOT_AVAILABLE, ""]
    cols = compute(main, index)
    base = next((c for c in cols if c.name == "baseline"), None)
    readings = _readings(cols)
    per = {c.name: effects.reading_effects(main, c.inputs) for c in readings if c.inputs is not None}
    budgets = {str(st.get("name")): study_budget(st.get("overrides") or [], st.get("parts"))
               for st in index.get("studies", [])}
    rows, names, moves, agree = effects.matrix(per)
    if figures_dir is not None and doc_dir is not None and rows:
        path = figures.readings_heatmap(rows, names, moves, agree, Path(figures_dir) / HEATMAP, dpi)
        rel = Path(os.path.relpath(path, doc_dir)).as_posix()
        out += [f"![What each reading moves]({rel})", ""]
    out += [f"Each reading of `conf/reading/` (docs/fidelity.md) was trained on the budget named below and evaluated "
            "by the main study's stages. " + baseline_check(main, base) + " A reading **moves** a row when the "
            f"difference is significant (Holm p < {effects.ALPHA:g} within the reading; tests: Fisher for Table I, Mann-Whitney U with the Hodges-Lehmann shift for medians), toward the paper "
            "when its value lies nearer the paper's than the baseline's does. Rows pooled over time steps "
            "(coactivation, the failure mode) have no test and are shown in the detail only.", ""]
    out += ["### The readings", ""]
    out += [f"- `{c.name}` ({budgets.get(c.name, '?')}): {reading_legend(c.name)}" for c in readings]
    out += [""]
    out += ["### What each reading moves", ""]
    rank = effects.ranking(per)
    out += [markdown(["reading", "toward the paper", "away", "rows tested", "moved toward", "moved away"],
                     rank.itertuples(index=False, name=None)), ""]
    out += _findings_by_study(cols)
    entry = best_combination(index)
    combo = next((c for c in cols if entry and c.name == entry["name"]), None)
    out += combination_lines(main, cols, entry, combo.inputs if combo else None, per.get(entry["name"]) if entry else None)
    out += factorial.section(main, index, load_study, study_dir)
    if not detail:
        return out
    out += ["### Detail: each reading against the baseline of its seeds", ""]
    for c in readings:
        out += [f"#### `{c.name}` ({budgets.get(c.name, '?')})", "",
                markdown(["row", "baseline", "reading", "reading − baseline [95 % CI], Holm p", "moves", "vs paper"],
                         effects.detail_rows(per.get(c.name, []))), ""]
    out += ["### Detail: every row of every study", "",
            "A cell is the study's value with its 95 % interval and the verdict against the paper (rules: the "
            "claims section; intervals: Wilson for counts, the distribution-free interval of the median for "
            "medians). The main study's column holds all its runs. Rows pooled over a study's runs (coactivation, "
            "the failure mode) are given per strength; the \"claim:\" rows are the claims table's, over all of "
            "a study's runs.", ""]
    all_rows = list(dict.fromkeys(k for c in cols for k in c.cells))
    valued = [r for r in all_rows if not r.startswith("claim: ")]
    claimed = [r for r in all_rows if r.startswith("claim: ")]
    for i in range(0, len(cols), MAX_STUDY_COLUMNS):
        chunk = cols[i:i + MAX_STUDY_COLUMNS]
        body = [[row] + [f"{c.cells[row].text} — {c.cells[row].verdict}" if row in c.cells else "—"
                         for c in chunk] for row in valued]
        out += [f"Values, studies {i + 1}-{i + len(chunk)} of {len(cols)}:", "",
                markdown(["row"] + [c.name for c in chunk], body, compact=True), ""]
    if claimed:
        out += ["The other claims of the claims table, verdict only (each study's values: its own report's claims "
                "table, computed from `<study>/`):", ""]
        for i in range(0, len(cols), MAX_STUDY_COLUMNS):
            chunk = cols[i:i + MAX_STUDY_COLUMNS]
            body = [[short_row(row).removeprefix("claim: ")] + [c.cells[row].verdict.split(" (")[0] if row in c.cells
                                                                 else "—" for c in chunk] for row in claimed]
            out += [f"Claims, studies {i + 1}-{i + len(chunk)} of {len(cols)}:", "",
                    markdown(["claim"] + [c.name for c in chunk], body, compact=True), ""]
    out += ["### Where the baseline differs: the readings that agree there, and what they cost", ""]
    lines = explanations(cols)
    out += (lines or ["The baseline of the sensitivity study differs from the paper on no row it measures."]) + [""]
    return out


def _findings_by_study(cols: Sequence[StudyResult]) -> list[str]:
    """The headline findings' verdicts per study (rows: studies; columns: the eight findings)."""
    from armrepro.report import findings

    studies = [c for c in cols if c.inputs is not None]
    if not studies:
        return []
    keys = [k for k, *_ in findings.SPECS]
    body = []
    for c in studies:
        fs = {f.key: f.verdict for f in findings.compute(c.inputs)}
        body.append([f"`{c.name}`"] + [fs.get(k, "n/a") for k in keys])
    legend = "; ".join(f"**{k}** = {claim}" for k, claim, *_ in findings.SPECS)
    return ["### The headline findings under each reading", "",
            "The verdicts of \"What this reproduction finds\" computed on each study's own runs (a study of "
            f"fewer seeds or one strength is judged on the cells it has; its tests have less power). {legend}.", "",
            markdown(["study"] + keys, body), ""]


def same_code_scale(main_col: StudyResult, base: StudyResult | None) -> list[str]:
    """How far two studies of the same code and reading differ by their seeds alone: the sensitivity baseline
    (fewer seeds) against the main study, in rows in agreement and verdicts that differ (a scale for the
    combination's margin); no lines without a baseline column."""
    if base is None:
        return []
    both = [k for k in base.cells if k in main_col.cells
            and {base.cells[k].verdict, main_col.cells[k].verdict} <= {claims.AGREES, claims.DIFFERS}]
    n_base = sum(base.cells[k].verdict == claims.AGREES for k in both)
    n_main = sum(main_col.cells[k].verdict == claims.AGREES for k in both)
    flips = sum(base.cells[k].verdict != main_col.cells[k].verdict for k in both)
    return [f"For scale, seeds alone: the sensitivity study's `{base.name}` ({base.n_runs} runs, the same code and "
            f"reading as the main study, fewer seeds) agrees on {n_base} of the {len(both)} rows both measure, the "
            f"main study on {n_main}; their verdicts differ on {flips} rows. A combination's margin no larger than "
            "this is not evidence that it reads the paper better.", ""]


def best_combination(index: dict[str, Any]) -> dict[str, Any] | None:
    """The index entry of the "best combination" study: the first whole-grid combination that is not a cell of
    the paper-literal factorial (a literal reading alone on the whole grid, or the pair: armrepro.report.factorial)."""
    from armrepro.report import factorial

    cells = {frozenset([factorial.EULER]), frozenset([factorial.ENTRY]), frozenset(factorial.FACTORS)}
    return next((st for st in index.get("studies", [])
                 if st.get("combination") and factorial.study_parts(st) not in cells), None)


def combination_lines(main: ReportInputs, cols: Sequence[StudyResult], entry: dict[str, Any] | None,
                      combo_inp: ReportInputs | None, effs: Sequence[Any] | None = None,
                      baseline: str = "baseline") -> list[str]:
    """The combination study (index ``entry``, its tables ``combo_inp``) beside the main study (``cols[0]``)."""
    out = ["### The best combination, on the whole grid", ""]
    if entry is None or combo_inp is None:
        return out + ["Not trained: set `sensitivity.combination` in params.yaml to the readings the ranking above "
                      "favours; the stage then trains them together on the profile's whole grid.", ""]
    combo = next(c for c in cols if c.name == entry["name"])
    main_col = cols[0]
    both = [k for k in combo.cells if k in main_col.cells]
    n_main = sum(main_col.cells[k].verdict == claims.AGREES for k in both)
    n_combo = sum(combo.cells[k].verdict == claims.AGREES for k in both)
    gained = [k for k in both if combo.cells[k].verdict == claims.AGREES and main_col.cells[k].verdict == claims.DIFFERS]
    lost = [k for k in both if combo.cells[k].verdict == claims.DIFFERS and main_col.cells[k].verdict == claims.AGREES]
    scale = same_code_scale(main_col, next((c for c in cols[1:] if c.name == baseline), None))
    t_main = results.table_i(main.eval_runs)
    t_combo = {(b.condition, b.strength): b for b in results.table_i(combo_inp.eval_runs).itertuples(index=False)}
    body = []
    for a in t_main.itertuples(index=False):
        b = t_combo.get((a.condition, a.strength))
        body.append([pct(a.strength), a.condition, f"{a.k}/{a.n} {interval(a.ci_lo, a.ci_hi)}",
                     f"{b.k}/{b.n} {interval(b.ci_lo, b.ci_hi)}" if b is not None else "—", paper_count(a)])
    from armrepro.report import effects

    effs = list(effs or [])
    toward = [e.row for e in effs if e.move == effects.TOWARD]
    away = [e.row for e in effs if e.move == effects.AWAY]
    verdict = (f"Against the main study's runs of the same seeds it moves {len(toward)} of {len(effs)} tested rows "
               f"toward the paper ({'; '.join(toward) or 'none'}) and {len(away)} away ({'; '.join(away) or 'none'})."
               if effs else "")
    return out + [
        *([verdict, ""] if verdict else []),
        f"By verdicts alone, `{entry['name']}` ({combo.n_runs} runs) agrees with the paper on {n_combo} of the "
        f"{len(both)} rows both studies measure; the main study (the current default) on {n_main}.", "",
        "- It brings into agreement: " + ("; ".join(short_row(k) for k in gained) or "nothing") + ".",
        "- It loses: " + ("; ".join(short_row(k) for k in lost) or "nothing") + ".", "",
        *scale,
        "Table I, trained k/n with the Wilson 95 % interval:", "",
        markdown(["force", "condition", "main study (default)", entry["name"], "paper"], body), "",
        "Whether it becomes the default is a decision argued in docs/fidelity.md (\"Which reading is the "
        "default\"); the old default stays one override away.", ""]


__all__ = ["Cell", "INDEX_DIR_KEY", "StudyResult", "baseline_check", "best_combination", "combination_lines", "common_strengths", "compute",
           "explanations", "load_study", "ranking", "read_index", "reading_legend", "restrict", "same_code_scale",
           "section", "strengths_of", "study_cells", "study_dir"]
