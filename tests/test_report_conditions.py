"""The report's conditions and strengths come from the study's own tables (issue 35): a fifth and sixth
condition (SAC, SAC-HER) shows in every table, figure and claim with "—" for the paper; no condition or strength
list is written in ``report/``; the arm drawn is the study's own."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers import ARM, N_SEEDS, build, make_outputs, section

from armrepro import algorithms
from armrepro.arm import ArmParams
from armrepro.logs import ReachLogWriter
from armrepro.publish import tables
from armrepro.report import claims, comparisons, conditions, findings, model_figure, results, study_arm
from armrepro.report import tables as T
from armrepro.report.inputs import load, under

REPORT_SRC = Path(__file__).resolve().parents[1] / "src" / "armrepro" / "report"
SAC = algorithms.Algorithm("sac", "SAC", batched=False, label="SAC", color="#9467bd", her_color="#8c564b")


# --- the order and the pairs ---------------------------------------------------------------------------------------
def test_conditions_follow_the_registry_no_her_first_and_strengths_ascending() -> None:
    df = pd.DataFrame({"algo": ["td3", "ddpg", "td3", "ddpg"], "her": [True, True, False, False],
                       "strength": [1.0, 0.5, 0.5, 1.0], "condition": ["TD3-HER", "DDPG-HER", "TD3", "DDPG"]})
    got = conditions.present(df)
    assert got.labels == ("DDPG", "DDPG-HER", "TD3", "TD3-HER")  # the paper's Table I order, from the registry
    assert got.her == ("DDPG-HER", "TD3-HER") and got.no_her == ("DDPG", "TD3")
    assert got.strengths == (0.5, 1.0) and got.strongest_first == (1.0, 0.5)
    assert [(p.no_her, p.her) for p in got.pairs] == [("DDPG", "DDPG-HER"), ("TD3", "TD3-HER")]
    only = conditions.present(df[df["condition"] == "TD3-HER"])  # only what is there: nothing invented
    assert only.labels == ("TD3-HER",) and only.strengths == (1.0,)
    assert conditions.present(pd.DataFrame({"condition": ["TD3", "DDPG-HER"], "strength": [1.0, 1.0]})).her == (
        "DDPG-HER",)  # a table with labels only: resolved through the registry


# --- a study with SAC and SAC-HER beside the paper's four conditions ----------------------------------------------
def _with_sac(root: Path) -> Path:
    """make_outputs' study plus SAC (no HER, like TD3) and SAC-HER (like TD3-HER) rows in every run table."""
    make_outputs(root)
    for path in (tables.EVAL_RUNS, tables.EVAL_CURVES, tables.SHRINK_RUNS, tables.COACT_HIST, tables.COACT_EXTREMES,
                 tables.COACT_NACTIVE):
        p = under(path, root)
        df = pd.read_csv(p)
        add = []
        for like, her in (("TD3", False), ("TD3-HER", True)):
            part = df[df["condition"] == like].copy()
            if part.empty:
                continue
            part["algo"], part["her"], part["condition"] = "sac", her, "SAC-HER" if her else "SAC"
            if "mcap" in part:
                part["mcap"] = ""  # no logs: Fig 5 keeps the paper's conditions' runs
            add.append(part)
        pd.concat([df, *add]).to_csv(p, index=False, float_format="%.10g")
    return root


@pytest.fixture(scope="module")
def sac_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(algorithms.ALGORITHMS, "sac", SAC)
        root = _with_sac(tmp_path_factory.mktemp("sac"))
        text = build(root).read_text()
        yield root, text


def _cells(text: str, n_cells: int) -> list[list[str]]:
    """The body rows of the markdown tables of ``text`` that have ``n_cells`` cells, split into stripped cells."""
    lines = text.splitlines()
    body = [ln for i, ln in enumerate(lines) if ln.startswith("| ")
            and not (i + 1 < len(lines) and lines[i + 1].startswith("|:"))]  # the header is followed by |:--
    rows = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in body]
    return [r for r in rows if len(r) == n_cells]


def test_table_i_has_sac_rows_with_no_paper_value(sac_study: tuple[Path, str]) -> None:
    _, text = sac_study
    sec = section(text, "## Table I")
    grid_head = next(ln for ln in sec.splitlines() if ln.startswith("| Maximum muscle force"))
    assert [c.strip() for c in grid_head.strip("|").split("|")] == [
        "Maximum muscle force (%)", "DDPG", "DDPG-HER", "TD3", "TD3-HER", "SAC", "SAC-HER"]
    long = {(r[0], r[1]): r for r in _cells(sec, 6)}  # force, condition, ours, CI, paper, Fisher p vs paper
    for force in ("100 %", "50 %"):
        for label, like in (("SAC", "TD3"), ("SAC-HER", "TD3-HER")):  # SAC's runs are copies of TD3's
            assert long[(force, label)][2:4] == long[(force, like)][2:4]
            assert long[(force, label)][4:] == [T.NOT_IN_PAPER, T.NOT_IN_PAPER]
        assert long[(force, "DDPG-HER")][4].endswith("/32)")  # the paper's own cells beside them
    her = {(r[0], r[1]): r for r in _cells(sec, 7)}  # force, algorithm, ..., Fisher p on the paper's counts
    assert her[("100 %", "SAC")][-1] == her[("50 %", "SAC")][-1] == T.NOT_IN_PAPER
    assert her[("100 %", "TD3")][-1] != T.NOT_IN_PAPER


def test_final_success_tables_and_curves_include_sac(sac_study: tuple[Path, str]) -> None:
    root, text = sac_study
    for heading in ("## Fig 3", "## Fig 4"):
        sec = section(text, heading)
        rows = {r[0]: r for r in _cells(sec, 9)}  # the final-evaluation table
        assert list(rows) == ["DDPG", "DDPG-HER", "TD3", "TD3-HER", "SAC", "SAC-HER"]
        for label in ("SAC", "SAC-HER"):
            cells = rows[label]
            assert cells[1] == str(N_SEEDS) and cells[3] == T.NOT_IN_PAPER and cells[5] == T.NOT_IN_PAPER
            assert cells[7] == T.NOT_IN_PAPER, cells  # no paper plateau either
        assert rows["TD3-HER"][3].startswith("≈")  # the paper's conditions keep the paper's values
        assert "| SAC " in section(text, heading).split("Mann-Whitney p, final success")[1]  # HER vs no HER per pair
    sb, _ = results.curve_bands(load(root).eval_curves)
    assert {"SAC", "SAC-HER"} <= set(sb["condition"])  # the bands the figure draws


def test_curve_figure_draws_every_condition(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(algorithms.ALGORITHMS, "sac", SAC)
    root = _with_sac(tmp_path / "o")
    inp = load(root)
    conds = conditions.of_study(inp)
    sb, tb = results.curve_bands(inp.eval_curves)
    drawn: list[str] = []
    from armrepro.report import figures

    real = figures._band

    def spy(ax, b, x, color, label, scale=1.0):  # noqa: ANN001, ANN202
        drawn.append(label)
        return real(ax, b, x, color, label, scale)

    monkeypatch.setattr(figures, "_band", spy)
    figures.learning_curves(sb, tb, 1.0, tmp_path / "f.png", 3, conds)
    assert f"SAC (n={N_SEEDS})" in drawn and f"SAC-HER (n={N_SEEDS})" in drawn and f"DDPG (n={N_SEEDS})" in drawn
    figures.coactivation_counts(inp.coact_nactive, tmp_path / "c.png", conds.her, conds.strongest_first)
    figures.activation_histograms(inp.coact_hist, inp.coact_extremes, 0.5, tmp_path / "a.png", 2, conds.her)


def test_claims_include_sac_with_no_paper_value(sac_study: tuple[Path, str]) -> None:
    root, text = sac_study  # (the fixture keeps SAC in the registry)
    found = claims.evaluate_claims(load(root))
    cmp = comparisons.compare(load(root).eval_runs, load(root).eval_curves)
    fs = findings.compute(load(root))
    by = {c.claim: c for c in found}
    for name in ("final success with HER (SAC-HER, 100 %)", "final success without HER (SAC, 50 %)",
                 "final time to target with HER (SAC-HER, 50 %)", "plateau time with HER (SAC-HER, 100 %)",
                 "HER vs no HER: fraction of controllers trained (SAC, 100 %)",
                 "HER vs no HER: final success (SAC, 50 %)",
                 "HER plateaus later at 50 % than at 100 % force (SAC-HER)"):
        assert name in by, sorted(by)
    for name in ("final success with HER (SAC-HER, 100 %)", "plateau time with HER (SAC-HER, 100 %)"):
        assert by[name].paper == claims.NOT_IN_PAPER_CELL and by[name].verdict == claims.NA
    sac_cmp = [c for c in cmp if c.algo == "SAC"]
    assert len(sac_cmp) == len(comparisons.METRICS) * 2 and all(c.paper_her == T.NOT_IN_PAPER for c in sac_cmp)
    assert len(cmp) == 3 * 3 * 2  # 3 metrics x 3 pairs x 2 strengths, one Holm family
    assert "Holm over the 18 comparisons" in next(f for f in fs if f.key == "trained").test
    sec = section(text, "## The paper's claims")
    assert re.search(r"\| final success with HER \(SAC-HER, 100 %\) +\| — \(not in the paper\) +\|", sec)
    # the paper's own rows keep their paper values
    assert by["final success with HER (DDPG-HER, 100 %)"].paper.startswith("paper:")


def test_every_section_and_figure_of_the_sac_study_is_written(sac_study: tuple[Path, str]) -> None:
    root, text = sac_study
    for heading in ("## Fig 6", "## Fig 7", "## Supplementary Fig 1", "## Supplementary Fig 3", "## Training cost"):
        assert "| SAC-HER " in section(text, heading), heading
    assert "| SAC " in section(text, "## Training cost")


# --- no condition or strength list in report/ ------------------------------------------------------------------------
def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


def written_conditions(source: str) -> list[tuple[int, str]]:
    """(line, text) of each string (docstrings aside) naming a condition of the registry, and of each literal
    tuple/list/set of two or more of the paper's strengths (fractions of F_max)."""
    tree = ast.parse(source)
    docs = _docstrings(tree)
    labels = [algorithms.condition_label(a, h) for a in algorithms.ALGORITHMS for h in (True, False)]
    word = re.compile(r"(?<![\w-])(" + "|".join(map(re.escape, labels)) + r")(?![\w-])")
    strengths = {0.5, 1.0}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            if word.search(node.value):
                out.append((node.lineno, node.value))
        elif isinstance(node, (ast.Tuple, ast.List, ast.Set)) and len(node.elts) >= 2:
            vals = [e.value for e in node.elts if isinstance(e, ast.Constant)]
            if len(vals) == len(node.elts) and all(isinstance(v, float) and v in strengths for v in vals):
                out.append((node.lineno, ast.unparse(node)))
    return out


def test_the_check_finds_a_written_condition_list() -> None:
    assert written_conditions('HER = ("DDPG-HER", "TD3-HER")\n') == [(1, "DDPG-HER"), (1, "TD3-HER")]
    assert written_conditions("S = (1.0, 0.5)\n") == [(1, "(1.0, 0.5)")]
    assert written_conditions('x = f"{c} without HER"\ndef f():\n    """DDPG-HER in a docstring."""\n') == []


def test_no_condition_or_strength_list_is_written_in_report() -> None:
    found = {p.name: written_conditions(p.read_text()) for p in sorted(REPORT_SRC.glob("*.py"))
             if p.name != "paper.py"}  # paper.py: the paper's published values, keyed by its conditions
    assert {k: v for k, v in found.items() if v} == {}


# --- the study's own arm ---------------------------------------------------------------------------------------------
def _run_with_arm(root: Path, arm: dict) -> Path:
    """A run directory with a config.yaml whose ``arm`` section is ``arm``, and an evaluation log naming it."""
    run = root / "runs" / "paper" / "sb3" / "algo=ddpg" / "her=False" / "strength=1.0" / "seed=0"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump({"algo": "ddpg", "her": False, "arm": arm, "strength": 1.0}))
    return run


def _log_naming(path: Path, run_dir: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with ReachLogWriter(path, metadata={"run": {"relpath": "x", "run_dir": run_dir}}, transforms=False) as w:
        q = np.radians([45.0, 60.0])
        w.add_step(reach=0, step=0, t=0.0, q=q, dq=np.zeros(2), excitation=np.zeros(6), activation=np.zeros(6),
                   hand=np.zeros(2), target_q=q, target_xy=np.zeros(2), radius=0.075, in_target=False)
        w.end_reach(reach=0, success=False, time_to_target=None, start_q=q, target_q=q, target_xy=np.zeros(2),
                    radius=0.075, n_steps=1)


def test_arm_is_read_from_a_run_config_named_by_the_evaluation_log(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    root = make_outputs(tmp_path / "out", logs=0)
    run = _run_with_arm(tmp_path, {"height": 1.95, "endpoint_from_elbow": 0.41})  # a taller arm: a longer upper arm
    runs = pd.read_csv(under(tables.EVAL_RUNS, root))
    mcap = runs.loc[0, "mcap"]
    _log_naming(root / mcap, run.as_posix())
    got = study_arm.study_arm(load(root))
    assert got.source == run / "config.yaml" and got.why_default == ""
    assert got.params.height == 1.95 and got.params.endpoint_from_elbow == 0.41
    assert got.params.upper_arm_length != ARM.upper_arm_length  # derived from the height: a different arm

    drawn: list[ArmParams] = []
    real = model_figure.arm_model
    monkeypatch.setattr(model_figure, "arm_model", lambda a, p, dpi=110: drawn.append(a) or real(a, p, dpi=dpi))
    text = build(root).read_text()
    assert drawn and drawn[0] == got.params  # the figure is drawn from the study's arm
    sec = section(text, "## The arm model (Fig 1)")
    assert "the study's own arm" in sec and "config.yaml" in sec
    assert re.search(r"\| BIC +\| biceps +\|", sec)


def test_arm_falls_back_to_the_default_and_says_why(tmp_path: Path) -> None:
    root = make_outputs(tmp_path / "out")  # its logs name no run directory
    got = study_arm.study_arm(load(root))
    assert got.source is None and got.params == ArmParams() and "names no run directory" in got.why_default
    text = build(root).read_text()
    sec = section(text, "## The arm model (Fig 1)")
    assert "the default arm, not read from the study: the evaluation log" in sec
    bare = make_outputs(tmp_path / "bare", logs=0)
    assert "none of its evaluation logs" in study_arm.study_arm(load(bare)).why_default


def test_a_config_that_is_not_an_arm_is_refused_naming_the_file(tmp_path: Path) -> None:
    p = tmp_path / "config.yaml"
    p.write_text("arm: {wingspan: 3}\n")
    with pytest.raises(ValueError, match="wingspan"):
        study_arm.arm_from_config(p)
    p.write_text("!!python/object:os.system {}\n")
    with pytest.raises(ValueError, match="not YAML"):
        study_arm.arm_from_config(p)
    default = ArmParams().moment_arms
    p.write_text(yaml.safe_dump({"arm": {"moment_arms": [list(r) for r in default], "endpoint_from_elbow": 0.3}}))
    assert study_arm.arm_from_config(p).moment_arms == default  # lists read as ArmParams' tuples


def test_a_condition_of_the_plan_with_every_run_missing_keeps_its_rows(tmp_path: Path) -> None:
    root = make_outputs(tmp_path / "o", logs=0, drop_condition="TD3")
    meta_path = under(tables.EVAL_META, root)
    meta = json.loads(meta_path.read_text())
    meta["missing_runs"] = [f"algo=td3/her=False/strength={s}/seed={k}: no done.json" for s in (0.5, 1.0)
                            for k in range(N_SEEDS)]
    meta["partial"] = True
    meta_path.write_text(json.dumps(meta))
    inp = load(root)
    assert conditions.of_study(inp).labels == ("DDPG", "DDPG-HER", "TD3", "TD3-HER")
    assert conditions.present(inp.eval_runs).labels == ("DDPG", "DDPG-HER", "TD3-HER")
    text = build(root).read_text()
    assert "PARTIAL RUN SET" in text
    assert re.search(r"\| 100 % +\| TD3 +\| n/a", section(text, "## Table I"))  # planned, not run: n/a, not dropped


def test_strengths_unknown_to_the_paper_get_their_own_figures(tmp_path: Path) -> None:
    root = make_outputs(tmp_path / "o")
    for path in (tables.EVAL_RUNS, tables.EVAL_CURVES, tables.SHRINK_RUNS, tables.COACT_HIST, tables.COACT_EXTREMES,
                 tables.COACT_NACTIVE):
        p = under(path, root)
        df = pd.read_csv(p)
        df.loc[np.isclose(df["strength"], 0.5), "strength"] = 0.75
        df.to_csv(p, index=False, float_format="%.10g")
    text = build(root).read_text()
    assert "## Learning curves, 75 % muscle force (no figure of the paper)" in text
    assert "## Fig 3 — learning curves, 100 % muscle force" in text and "## Fig 4" not in text
    assert (under(tables.FIGURES, root) / "learning_curves_75.png").is_file()
    long = {(r[0], r[1]): r for r in _cells(section(text, "## Table I"), 6)}
    assert long[("75 %", "DDPG-HER")][4:] == [T.NOT_IN_PAPER, T.NOT_IN_PAPER]  # the paper has no 75 % cell
    assert long[("75 %", "DDPG-HER")][2] == f"{N_SEEDS}/{N_SEEDS} = 1.00"


def test_a_study_with_no_run_renders_without_a_condition(tmp_path: Path) -> None:
    from armrepro.report.document import write_report
    from armrepro.report.inputs import ReportInputs

    empty = {"eval_runs": tables.EVAL_RUN_COLUMNS, "eval_curves": tables.EVAL_CURVE_COLUMNS,
             "shrink_runs": tables.SHRINK_RUN_COLUMNS, "coact_hist": tables.COACT_HIST_COLUMNS,
             "coact_extremes": tables.COACT_EXTREME_COLUMNS, "coact_nactive": tables.COACT_NACTIVE_COLUMNS}
    inp = ReportInputs(outputs=tmp_path, **{k: pd.DataFrame(columns=c) for k, c in empty.items()})
    assert conditions.of_study(inp).labels == () and conditions.of_study(inp).strengths == ()
    text = write_report(inp).read_text()
    assert "## Table I" in text and "## Fig 3" not in text  # no strength: no per-strength figure
    assert "the default arm, not read from the study: the study has no evaluated run" in text
