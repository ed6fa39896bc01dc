"""Report stage: sections, figures, statistics, Fig 5 picking rule, determinism, partial warning."""

from __future__ import annotations

import hashlib
import math
import re
import shutil
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from helpers import ARM, PNG_MAGIC, build, figure_links, make_outputs, section

from armrepro.arm import endpoint
from armrepro.publish import tables
from armrepro.report import claims, examples, paper, results, stats
from armrepro.report.document import FIGURE_FILES
from armrepro.report.inputs import load, under
from armrepro.stages import report as stage


# --- the report of the synthetic outputs (helpers.make_outputs) ------------------------------------
@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    root = make_outputs(tmp_path_factory.mktemp("outputs"))
    path = build(root)
    return root, path.read_text()


def digest(root: Path) -> dict[str, str]:
    files = [under(tables.REPORT, root), *sorted(under(tables.FIGURES, root).glob("*.png"))]
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


# --- report content ----------------------------------------------------------------------------
def test_report_has_every_section(built: tuple[Path, str]) -> None:
    _, text = built
    for heading in ("## The arm model (Fig 1)", "## Run set", "## Table I", "## Fig 3", "## Fig 4", "## Fig 5", "## Fig 6", "## Fig 7",
                    "## Supplementary Fig 1", "## Supplementary Fig 2", "## Supplementary Fig 3",
                    "## The paper's claims", "## Training cost per run"):
        assert heading in text, heading
    assert "WARNING" not in text
    assert "`abc1234`" in text and "| numpy" in text and "paper" in section(text, "## Run set")
    row = [ln for ln in section(text, "## Run set").splitlines() if "code fingerprint of the runs" in ln]
    assert len(row) == 1 and "`f00dfeedf00dfeed`" in row[0]  # the runs' code identity, from the evaluate meta


def test_report_opens_with_fig1_drawn_from_our_parameters(built: tuple[Path, str]) -> None:
    root, text = built
    assert text.index("## The arm model (Fig 1)") < text.index("## Run set")
    sec = section(text, "## The arm model (Fig 1)")
    assert "not the paper's image" in sec and "ArmParams" in sec
    link = figure_links(sec)
    assert [Path(x).name for x in link] == [FIGURE_FILES["fig1"]]
    assert (under(tables.REPORT, root).parent / link[0]).read_bytes()[:8] == PNG_MAGIC
    assert re.search(r"\| BIC +\| biceps +\| \+0\.028 +\| \+0\.028 +\| 849 ", sec)


def test_linked_figures_exist_and_are_png(built: tuple[Path, str]) -> None:
    root, text = built
    links = figure_links(text)
    assert sorted(Path(link).name for link in links) == sorted(FIGURE_FILES.values())
    for link in links:
        assert not Path(link).is_absolute()
        p = under(tables.REPORT, root).parent / link
        assert p.read_bytes()[:8] == PNG_MAGIC
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100


def test_table_i_counts_match_recount(built: tuple[Path, str]) -> None:
    root, text = built
    runs = load(root).eval_runs
    sec = section(text, "## Table I")
    for (cond, strength), part in runs.groupby(["condition", "strength"]):
        k, n = int(part["trained"].sum()), len(part)
        row = next(line for line in sec.splitlines()
                   if line.startswith(f"| {100 * strength:g} %") and f"| {cond} " in line)
        assert f"{k}/{n} = {k / n:.2f}" in row
        lo, hi = stats.wilson_interval(k, n)
        assert f"[{lo:.2f}, {hi:.2f}]" in row
        assert f"{paper.TABLE_I[(cond, strength)]:.2f} ({paper.table_i_count(cond, strength)}/32)" in row


def test_paper_values_are_labelled(built: tuple[Path, str]) -> None:
    _, text = built
    sec = section(text, "## Table I")
    header = next(line for line in sec.splitlines() if "ours: trained k/n" in line)
    assert "paper (Table I" in header
    rows = [line for line in section(text, "## The paper's claims").splitlines()
            if line.startswith("| ") and not line.startswith("| claim")]
    assert len(rows) >= 20
    for row in rows:
        cells = re.split(r"(?<!\\)\|", row)
        paper_cell = cells[2].strip()
        assert paper_cell.startswith("paper:"), row
        assert re.search(r"\((§|Table|Fig|Suppl)", paper_cell), row
        assert cells[5].strip() in {"**agrees**", "**differs**", "**n/a (not enough data)**"}
    fig3 = section(text, "## Fig 3")
    assert "paper: time to target" in fig3 and "≈ 0.3 s" in fig3 and "paper: final success" in fig3


def test_no_coactivation_data_and_missing_condition(tmp_path: Path) -> None:
    root = make_outputs(tmp_path / "o", coact=False, logs=0, drop_condition="TD3")
    text = build(root).read_text()
    assert "No DDPG-HER or TD3-HER controller passed the > 90 % final-success rule" in section(
        text, "## Supplementary Fig 1")
    assert "no coactivation counts to show (n/a)" in section(text, "## Supplementary Fig 3")
    # TD3 is neither in the study's tables nor in its plan (meta.json lists no missing run): no Table I column or
    # row (tests/test_report_conditions.py: a condition of the plan whose runs are all missing keeps its rows)
    grid = next(ln for ln in section(text, "## Table I").splitlines() if ln.startswith("| Maximum muscle force"))
    assert [c.strip() for c in grid.strip("|").split("|")][1:] == ["DDPG", "DDPG-HER", "TD3-HER"]
    assert not re.search(r"\| 100 % +\| TD3 +\| n/a", section(text, "## Table I"))
    fig5 = section(text, "## Fig 5")
    for role in ("good", "borderline", "poor"):  # logs=0: no run has an MCAP log, so none is a candidate
        row = next(line for line in fig5.splitlines() if line.startswith(f"| {role} "))
        assert [c.strip() for c in row.strip().strip("|").split("|")[1:5]] == ["n/a"] * 4, row
    for link in figure_links(text):
        assert (under(tables.REPORT, root).parent / link).read_bytes()[:8] == PNG_MAGIC
    assert "n/a (not enough data)" in section(text, "## The paper's claims")


# --- statistics ----------------------------------------------------------------------------------
def test_wilson_interval_hand_computed() -> None:
    z = 1.959963984540054
    lo, hi = stats.wilson_interval(5, 10)
    half = z * math.sqrt(0.25 / 10 + z * z / 400) / (1 + z * z / 10)
    assert lo == pytest.approx(0.5 - half, abs=1e-12) and hi == pytest.approx(0.5 + half, abs=1e-12)
    assert (round(lo, 4), round(hi, 4)) == (0.2366, 0.7634)
    lo0, hi0 = stats.wilson_interval(0, 10)
    assert lo0 == 0.0 and hi0 == pytest.approx(z * z / 10 / (1 + z * z / 10), abs=1e-12)
    assert all(math.isnan(v) for v in stats.wilson_interval(0, 0))


def test_fisher_exact_hand_computed() -> None:
    odds, p = stats.fisher_exact(3, 4, 1, 4)  # [[3, 1], [1, 3]]: hypergeometric, two-sided
    assert p == pytest.approx(34 / 70, abs=1e-12)
    assert odds == pytest.approx(9.0)
    assert stats.fisher_exact(4, 4, 0, 4)[1] == pytest.approx(2 / 70, abs=1e-12)
    assert math.isnan(stats.fisher_exact(1, 0, 1, 4)[1])
    # on the paper's Table I counts: DDPG-HER 32/32 vs DDPG 11/32 at 100 % (one run of each: the pair is present)
    t = results.her_tests(pd.DataFrame({"condition": ["DDPG", "DDPG-HER"], "strength": [1.0, 1.0],
                                        "trained": [False, True]}))
    row = t[(t["algo"] == "DDPG") & (t["strength"] == 1.0)].iloc[0]
    assert row["paper_p"] == pytest.approx(stats.fisher_exact(32, 32, 11, 32)[1])


def test_plateau_time_on_crafted_curve() -> None:
    minutes = [0, 5, 10, 15, 20, 25, 30, 33.3]
    assert stats.plateau_time(minutes, [0, 0.2, 0.5, 0.8, 0.96, 1.0, 0.99, 1.0]) == 20
    assert stats.plateau_time(minutes[::-1], [0, 0.2, 0.5, 0.8, 0.96, 1.0, 0.99, 1.0][::-1]) == 20
    assert stats.plateau_time(minutes, [0, 0.1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.8]) == 33.3  # still rising
    assert stats.plateau_time([0, 5, 10], [0.5, np.nan, 0.5]) == 0  # NaN ignored
    assert math.isnan(stats.plateau_time(minutes, [0.0] * 8))  # ends at 0: no plateau
    assert math.isnan(stats.plateau_time([0], [1.0]))


def test_band_skips_nan_values() -> None:
    df = pd.DataFrame({"c": ["a"] * 4, "x": [1, 1, 1, 1], "y": [0.2, np.nan, 0.4, 0.6]})
    b = stats.band(df, ["c"], "x", "y").iloc[0]
    assert (b["n"], b["n_value"]) == (4, 3)
    assert (b["median"], b["q25"], b["q75"]) == pytest.approx((0.4, 0.3, 0.5))


def test_claim_verdicts() -> None:
    assert claims.verdict(True) == "agrees" and claims.verdict(False) == "differs"
    assert claims.verdict(None) == "n/a (not enough data)"
    base = {"algo": "td3", "her": True, "strength": 1.0, "condition": "TD3-HER", "muscle": "all"}
    for frac, expect in ((0.85, 0.85), (0.6, 0.6)):
        e = pd.DataFrame([{**base, "n_commands": 10, "frac_below": 0, "frac_above": 0, "frac_extreme": frac}])
        assert results.extremes_pooled(e) == (pytest.approx(expect), 10)
    empty = pd.DataFrame(columns=list(base) + ["n_commands", "frac_extreme"])
    assert math.isnan(results.extremes_pooled(empty)[0])


# --- Fig 5 ---------------------------------------------------------------------------------------
def test_pick_examples_rule() -> None:
    rows = [("TD3-HER", 1.0, 0, 1.00, 0.35), ("DDPG-HER", 0.5, 3, 1.00, 0.30), ("TD3", 1.0, 2, 0.0, np.nan),
            ("DDPG", 1.0, 1, 0.0, np.nan), ("DDPG-HER", 1.0, 4, 0.40, 0.4), ("TD3", 0.5, 5, 0.56, 0.5),
            ("TD3", 1.0, 6, 0.1, 0.6)]
    runs = pd.DataFrame(rows, columns=["condition", "strength", "seed", "fraction_success", "ttt_median"])
    p = examples.pick_examples(runs)
    assert (p["good"]["condition"], p["good"]["seed"]) == ("DDPG-HER", 3)  # tie at 1.0 -> faster
    assert (p["poor"]["condition"], p["poor"]["seed"]) == ("DDPG", 1)  # tie at 0 -> DDPG before TD3
    assert (p["borderline"]["condition"], p["borderline"]["seed"]) == ("TD3", 5)  # |0.56-0.5| < |0.40-0.5|
    one = examples.pick_examples(runs.iloc[:1])
    assert (one["good"]["condition"], one["good"]["seed"]) == ("TD3-HER", 0)  # the only run
    assert one["poor"] is None and one["borderline"] is None
    assert all(v is None for v in examples.pick_examples(runs.iloc[:0]).values())


def test_choose_reach_prefers_success_near_27_cm() -> None:
    start = np.radians([45.0, 60.0])
    s_xy = endpoint(ARM, start)
    rows = []
    for r, (d, ok) in enumerate([(0.27, False), (0.05, True), (0.30, True), (0.5, True)]):
        rows.append({"reach": r, "success": ok, "start_q1": start[0], "start_q2": start[1],
                     "target_x": s_xy[0] + d, "target_y": s_xy[1]})
    df = pd.DataFrame(rows)
    assert examples.choose_reach(df, ARM) == 2
    assert examples.choose_reach(df.assign(success=False), ARM) == 0
    assert examples.choose_reach(df, ARM, prefer_success=False) == 0  # the failed reach
    assert examples.choose_reach(df.assign(success=True), ARM, prefer_success=False) == 0  # none failed
    assert examples.choose_reach(df.iloc[:0], ARM) is None


def test_fig5_uses_the_logged_runs(built: tuple[Path, str]) -> None:
    _, text = built
    sec = section(text, "## Fig 5")
    assert "closest to 0.5" in sec and "27 cm" in sec
    good = next(line for line in sec.splitlines() if line.startswith("| good"))
    poor = next(line for line in sec.splitlines() if line.startswith("| poor"))
    assert re.search(r"\| 1\.00 +\|", good) and "success" in good
    assert re.search(r"\| 0\.00 +\|", poor) and "failed" in poor
    assert "paper" in sec and "Fig 5A" in sec


# --- determinism, partial runs, CLI ------------------------------------------------------------------
def test_rerun_is_byte_identical(built: tuple[Path, str], tmp_path: Path) -> None:
    root, _ = built
    first = digest(root)
    assert len(first) == 1 + len(FIGURE_FILES)
    build(root)  # unchanged rerun in place
    assert digest(root) == first
    copy = tmp_path / "b"  # same tables elsewhere, figures rendered from scratch
    shutil.copytree(root, copy)
    shutil.rmtree(under(tables.FIGURES, copy))
    build(copy)
    assert digest(copy) == first


def test_partial_run_set_warns_at_top(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = make_outputs(tmp_path / "p", partial=True, logs=0)
    assert stage.main(["--study", str(root)]) == stage.EXIT_PARTIAL
    err = capsys.readouterr().err
    assert "partial" in err and "seed=9" in err
    assert not under(tables.REPORT, root).exists()
    assert stage.main(["--study", str(root), "--allow-partial"]) == 0
    text = under(tables.REPORT, root).read_text()
    warn = text.index("WARNING: PARTIAL RUN SET")
    assert warn < text.index("## Run set") and warn < text.index("## Table I")
    assert "algo=td3/her=True/strength=0.5/seed=9" in text[:text.index("## Run set")]


def test_missing_table_exits_nonzero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = make_outputs(tmp_path / "m", logs=0)
    under(tables.SHRINK_RUNS, root).unlink()
    assert stage.main(["--study", str(root)]) == stage.EXIT_MISSING_TABLE
    err = capsys.readouterr().err
    assert "shrink_target/runs.csv" in err and "shrink_target stage" in err


def test_compact_markdown_is_the_same_table_unpadded() -> None:
    """The wide why.md table is written unpadded: the same header, cells and escaped '|' as the padded table."""
    from armrepro.report.tables import markdown

    rows = [["a long cell " * 5, "x|y"], ["b", "z"]]

    def cells(text: str) -> list[list[str]]:
        return [[c.strip() for c in line.strip().strip("|").split(" | ")] for line in text.splitlines()
                if not line.startswith("|:")]

    compact, padded = markdown(["row", "col"], rows, compact=True), markdown(["row", "col"], rows)
    assert cells(compact) == cells(padded) and len(compact) < len(padded)
    assert compact.splitlines()[1] == "|:---|:---|" and "x\\|y" in compact
