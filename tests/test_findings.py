"""What the reproduction finds: HER-vs-no-HER comparisons, headline findings, readings by effect, published counts."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import build, make_outputs, section

from armrepro.report import comparisons as K
from armrepro.report import effects as E
from armrepro.report import facts, findings, stats
from armrepro.report.inputs import load

ROOT = Path(__file__).resolve().parents[1]
PUBLISHED = ROOT / "results" / "paper"


# --- statistics ---------------------------------------------------------------------------------------------
def test_newcombe_interval_matches_newcombes_worked_examples() -> None:
    # Newcombe (1998), Stat Med 17:873, Table II, method 10: 56/70 vs 48/80 -> 0.0524 to 0.3339;
    # 9/10 vs 3/10 -> 0.1705 to 0.8090
    lo, hi = stats.proportion_difference_interval(56, 70, 48, 80)
    assert (round(lo, 4), round(hi, 4)) == (0.0524, 0.3339)
    lo, hi = stats.proportion_difference_interval(9, 10, 3, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.1705, 0.8090)
    assert all(math.isnan(x) for x in stats.proportion_difference_interval(1, 0, 1, 2))


def test_bootstrap_p_counts_both_tails_and_is_never_zero() -> None:
    assert stats.bootstrap_p(np.ones(999)) == pytest.approx(2 / 1000)
    assert stats.bootstrap_p(np.zeros(99)) == 1.0  # every draw at 0: no evidence
    assert stats.bootstrap_p(np.r_[-np.ones(500), np.ones(500)]) == 1.0
    assert math.isnan(stats.bootstrap_p([math.nan]))


def test_plateau_difference_censors_a_curve_that_never_rises() -> None:
    minutes = [0.0, 5.0, 10.0, 15.0, 20.0]
    early = np.tile([0.0, 0.5, 1.0, 1.0, 1.0], (10, 1))  # plateaus at 10 min
    flat = np.zeros((10, 5))  # never acquires a target: censored at 25 min
    est, lo, hi, p = stats.plateau_difference(minutes, early, flat, censor_at=25.0)
    assert est == -15.0 and lo == hi == -15.0 and p < 0.01
    est, lo, hi, p = stats.plateau_difference(minutes, early, early.copy(), censor_at=25.0)
    assert est == 0.0 and p == 1.0


# --- comparisons on crafted run tables -----------------------------------------------------------------------
def _runs(spec: dict[tuple[str, float], list[float]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run and curve tables from {(condition, strength): final successes}; curves rise linearly to the final."""
    runs, curves = [], []
    for (cond, s), finals in spec.items():
        for seed, f in enumerate(finals):
            key = {"condition": cond, "strength": s, "seed": seed}
            runs.append({**key, "fraction_success": f, "trained": f > 0, "ttt_median": 0.3 if f > 0 else math.nan})
            fast = cond.endswith("-HER")
            for m in (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 33.3):
                level = f * min(1.0, m / (10.0 if fast else 33.3))
                curves.append({**key, "sim_minutes": m, "fraction_success": level})
    return pd.DataFrame(runs), pd.DataFrame(curves)


def test_comparisons_judge_direction_and_significance_after_holm() -> None:
    n = 32
    runs, curves = _runs({
        ("DDPG", 1.0): [0.0] * 24 + [0.1] * 8,        # HER far better: holds
        ("DDPG-HER", 1.0): [1.0] * n,
        ("TD3", 1.0): [1.0] * n,                      # HER far worse: contradicted
        ("TD3-HER", 1.0): [0.0] * 24 + [0.5] * 8,
    })
    got = {(c.metric, c.algo): c for c in K.compare(runs, curves)}
    assert len(got) == 6  # 3 metrics x 2 algorithms at the one strength present
    assert got[("trained", "DDPG")].verdict == K.HOLDS
    assert got[("trained", "DDPG")].her == "32/32" and got[("trained", "DDPG")].no_her == "8/32"
    assert got[("final success", "DDPG")].verdict == K.HOLDS
    assert got[("trained", "TD3")].verdict == K.CONTRADICTED
    assert got[("final success", "TD3")].verdict == K.CONTRADICTED
    assert got[("plateau", "DDPG")].effect < 0  # HER's median curve plateaus earlier
    p = [c.p for c in got.values()]
    assert [c.p_holm for c in got.values()] == pytest.approx(list(stats.holm(p)))


def test_a_small_difference_is_not_shown_and_the_summary_says_partly() -> None:
    runs, curves = _runs({("DDPG", 1.0): [1.0] * 7 + [0.0], ("DDPG-HER", 1.0): [1.0] * 8,
                          ("TD3", 1.0): [0.0] * 8, ("TD3-HER", 1.0): [1.0] * 8})
    got = {(c.metric, c.algo): c.verdict for c in K.compare(runs, curves)}
    assert got[("trained", "DDPG")] == K.NOT_SHOWN  # 8/8 vs 7/8
    assert got[("trained", "TD3")] == K.HOLDS  # 8/8 vs 0/8, Holm p < 0.05
    assert K.summarise([got[("trained", "DDPG")], got[("trained", "TD3")]]) == "partly"
    assert K.summarise([K.NOT_SHOWN, K.CONTRADICTED]) == K.CONTRADICTED
    assert K.summarise([K.NA]) == K.NA and K.summarise([K.HOLDS, K.NA]) == K.HOLDS


# --- readings by effect ------------------------------------------------------------------------------------------
def _inputs(tmp: Path, spec: dict[tuple[str, float], list[float]]) -> object:
    runs, curves = _runs(spec)

    class Inp:  # the two tables reading_effects reads
        eval_runs = runs
        eval_curves = curves
    return Inp()


def test_a_reading_moves_a_row_only_when_significant_and_toward_the_paper_when_nearer() -> None:
    base = _inputs(Path("."), {("DDPG", 1.0): [1.0] * 16, ("DDPG-HER", 1.0): [1.0] * 16})
    # the reading: DDPG without HER ends near the paper's 10 %, DDPG-HER one seed worse (not significant)
    read = _inputs(Path("."), {("DDPG", 1.0): [0.1] * 8, ("DDPG-HER", 1.0): [1.0] * 7 + [0.0]})
    effs = {e.row: e for e in E.reading_effects(base, read)}
    assert effs["final success: DDPG, 100 %"].move == E.TOWARD  # 1.0 -> 0.1, the paper's ≈ 0.10
    assert effs["final success: DDPG, 100 %"].agrees is True
    assert effs["Table I: DDPG-HER, 100 %"].move == E.NOT_MOVED
    assert effs["Table I: DDPG-HER, 100 %"].baseline == "8/8"  # the baseline restricted to the reading's seeds
    rank = E.ranking({"r": list(effs.values())})
    assert rank.loc[0, "toward"] == 1 and rank.loc[0, "away"] == 0


def test_a_reading_that_breaks_her_moves_away() -> None:
    base = _inputs(Path("."), {("DDPG-HER", 1.0): [1.0] * 16})
    read = _inputs(Path("."), {("DDPG-HER", 1.0): [0.0] * 16})
    effs = {e.row: e for e in E.reading_effects(base, read)}
    assert effs["Table I: DDPG-HER, 100 %"].move == E.AWAY
    assert effs["final success: DDPG-HER, 100 %"].move == E.AWAY


# --- the report opens with its findings -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def report_text(tmp_path_factory: pytest.TempPathFactory) -> str:
    return build(make_outputs(tmp_path_factory.mktemp("outputs"))).read_text()


def test_report_opens_with_what_it_finds_within_one_screen(report_text: str) -> None:
    lines = report_text.splitlines()
    assert lines[0].startswith("# Reproduction report") and lines[2] == "## What this reproduction finds"
    sec = section(report_text, "## What this reproduction finds")
    assert len(sec.splitlines()) <= 40
    for _, claim, *_ in findings.SPECS:
        assert claim in sec
    assert re.search(r"\*\*(holds|partly|contradicted|not shown|n/a)\*\*", sec)


def test_claims_table_has_her_vs_no_her_rows_per_algorithm_and_force(report_text: str) -> None:
    sec = section(report_text, "## The paper's claims")
    for metric in ("fraction of controllers trained", "final success", "plateau time"):
        for where in ("DDPG, 100 %", "TD3, 100 %", "DDPG, 50 %", "TD3, 50 %"):
            assert f"HER vs no HER: {metric} ({where})" in sec


def test_findings_on_the_synthetic_study(tmp_path: Path) -> None:
    # make_outputs: HER ends near 0.97, no HER near 0.1, but only 5 seeds per cell: the smallest two-sided
    # Mann-Whitney p of 5 against 5 is 0.0079, and Holm over the 12 comparisons lifts it above 0.05
    fs = {f.key: f for f in findings.compute(load(make_outputs(tmp_path)))}
    assert fs["success"].verdict == K.NOT_SHOWN
    assert "+" in fs["success"].evidence  # the effect is still reported, with its sign
    assert fs["time"].verdict == K.HOLDS  # ttt ≈ 0.3 s in the synthetic runs
    lines = findings.brief(list(fs.values()))
    assert 1 <= len(lines) <= 5 and all(line.startswith("- **") for line in lines)


# --- fact markers ------------------------------------------------------------------------------------------------
def test_fact_markers_are_checked_and_filled(tmp_path: Path) -> None:
    root = make_outputs(tmp_path / "out")
    doc = tmp_path / "doc.md"
    doc.write_text("DDPG-HER trained <!--fact:main.table_i.DDPG-HER.100-->9/9<!--/fact--> "
                   "and <!--fact:main.nonsense-->x<!--/fact-->.\n")
    bad = facts.check([doc], root)
    assert any("quoted as '9/9', the tables give '5/5'" in b for b in bad)
    assert any("unknown fact 'main.nonsense'" in b for b in bad)
    assert facts.fill([doc], root) == 1
    assert "<!--fact:main.table_i.DDPG-HER.100-->5/5<!--/fact-->" in doc.read_text()


@pytest.mark.skipif(not (PUBLISHED / "stamp.json").is_file(), reason="no published paper-profile results")
def test_every_count_quoted_in_readme_and_docs_agrees_with_the_committed_tables() -> None:
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    assert sum(len(facts.markers(p.read_text())) for p in docs) >= 50  # the counts are quoted through markers
    assert facts.check(docs, PUBLISHED) == []


@pytest.mark.skipif(not (PUBLISHED / "stamp.json").is_file(), reason="no published paper-profile results")
def test_published_report_and_why_md_agree_with_the_committed_tables() -> None:
    text = (PUBLISHED / "report.md").read_text()
    sec = section(text, "## What this reproduction finds")
    for f in findings.compute(load(PUBLISHED)):
        row = next(line for line in sec.splitlines() if line.startswith(f"| {f.claim} "))
        assert f"**{f.verdict}**" in row, f.key
    row = next(line for line in section(text, "## Run set").splitlines() if line.startswith("| git commit"))
    commit = re.search(r"`([0-9a-f]{40})`", row)
    assert commit and "clean" in row  # the code is a clean commit's; a dirty tree is only quoted as the runs' record
    assert text.count("-dirty") == row.count("-dirty") <= 1 and "the runs recorded" in row
    assert "Not available: the sensitivity stage did not run" not in text
    why_md = (PUBLISHED / "sensitivity" / "why.md").read_text()
    first_block = why_md.split("\n\n")[2]
    assert first_block.startswith("![What each reading moves]")
    widest = max((line.count("|") - 1 for line in why_md.splitlines() if line.startswith("|")), default=0)
    assert widest <= 10
