"""The sensitivity study (stages/sensitivity.py), its report section (report/why.py) and the
extra-training selection (stages/extra_training.py): plans, queues, intervals and verdicts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from armrepro.report import claims, stats, why
from armrepro.report.why import Cell, StudyResult
from armrepro.stages import extra_training as xt
from armrepro.study.spec import RunSpec
from armrepro.stages.sensitivity import BASELINE, studies, study_plans, training_queue


def test_studies_baseline_first_each_reading_over_the_same_grid() -> None:
    plan = studies(["action-noise", "baseline", "joint-damping"], 8, [1.0, 0.5])
    assert [s.name for s in plan] == [BASELINE, "action-noise", "joint-damping"]
    assert plan[0].overrides == ("seed=range(0,8)", "strength=1.0,0.5")
    assert plan[1].overrides == (*plan[0].overrides, "reading=[action-noise]")
    assert plan[2].stage_args()[-2:] == ["--override", "reading=[joint-damping]"]
    with pytest.raises(ValueError, match="twice"):
        studies(["das3-hill", "das3-hill"], 8, [1.0])
    with pytest.raises(ValueError, match="n_seeds"):
        studies([], 0, [1.0])


def test_a_larger_budget_for_one_reading_and_the_baseline_covers_it() -> None:
    from armrepro.stages.sensitivity import parse_more

    more = parse_more(["joint-damping=16@0.5,1.0", "action-noise=12"])
    assert more == {"joint-damping": (16, (0.5, 1.0)), "action-noise": (12, ())}
    plan = {s.name: s.overrides for s in studies(["action-noise", "joint-damping", "das3-hill"], 8, [1.0], more)}
    assert plan[BASELINE] == ("seed=range(0,16)", "strength=1.0,0.5")  # the most seeds, every strength
    assert plan["joint-damping"][:2] == ("seed=range(0,16)", "strength=0.5,1.0")
    assert plan["action-noise"][:2] == ("seed=range(0,12)", "strength=1.0")  # strengths: the study's
    assert plan["das3-hill"][:2] == ("seed=range(0,8)", "strength=1.0")
    for bad in ("joint-damping", "joint-damping=0", "joint-damping=16@1.5", "=16", "x=y"):
        with pytest.raises(ValueError, match="bad budget"):
            parse_more([bad])
    # params.yaml `more: [joint-damping=16@0.5,1.0]` is a YAML flow list of two items: named, not a crash
    import yaml
    with pytest.raises(ValueError, match="quote the entry"):
        parse_more(yaml.safe_load("more: [joint-damping=16@0.5,1.0]")["more"])
    assert parse_more(yaml.safe_load('more: ["joint-damping=16@0.5,1.0"]')["more"]) == {"joint-damping": (16, (0.5, 1.0))}
    with pytest.raises(ValueError, match="not studied"):
        studies(["das3-hill"], 8, [1.0], {"joint-damping": (16, ())})


def test_queue_trains_a_run_shared_by_studies_once_costliest_first(tmp_path: Path) -> None:
    plan = studies(["shared-hparams"], 2, [1.0])
    queue = training_queue(list(study_plans(tmp_path, "smoke", "batched", plan).values()))
    dirs = [g[0].run_dir.parent.relative_to(tmp_path / "runs" / "smoke" / "batched").as_posix() for g in queue]
    # shared-hparams changes only DDPG (it gives DDPG TD3's values): its TD3 runs are the baseline's
    assert sorted(dirs) == sorted([f"algo={a}/her={h}/strength=1.0" for a in ("ddpg", "td3") for h in (False, True)]
                                  + [f"reading=shared-hparams/algo=ddpg/her={h}/strength=1.0" for h in (False, True)])
    assert all([r.key.seed for r in g] == [0, 1] for g in queue)
    assert dirs[0].startswith("algo=td3")  # TD3 (one update per step, twin critics) costs the most
    # a finished run leaves the queue
    first = queue[0][0]
    first.run_dir.mkdir(parents=True)
    done = {"config_hash": first.config_hash, "code_fingerprint": _fingerprint()}
    (first.run_dir / "done.json").write_text(__import__("json").dumps(done))
    again = training_queue(list(study_plans(tmp_path, "smoke", "batched", plan).values()))
    assert sum(len(g) for g in again) == sum(len(g) for g in queue) - 1


def test_readings_studied_together_share_the_runs_each_changes_alone(tmp_path: Path) -> None:
    """`a+b` is one study of both readings (relabel-penalty alone and with shared-hparams):
    its runs are those of the readings active in each condition, so a condition one reading leaves
    alone trains once, under the other reading's directory."""
    from armrepro.stages.sensitivity import reading_parts

    plan = studies(["relabel-penalty", "relabel-penalty+shared-hparams"], 2, [1.0])
    assert plan[2].name == "relabel-penalty+shared-hparams"
    assert plan[2].overrides[-1] == "reading=[relabel-penalty,shared-hparams]"
    dirs = {st.name: {r.run_dir.parent.relative_to(tmp_path / "runs" / "smoke" / "batched").as_posix()
                      for r in _grid(tmp_path, st)} for st in plan}
    assert dirs["relabel-penalty+shared-hparams"] == {
        "algo=td3/her=False/strength=1.0",  # neither reading changes TD3 without HER: the baseline's runs
        "reading=relabel-penalty/algo=td3/her=True/strength=1.0",  # shared-hparams leaves TD3 alone
        "reading=shared-hparams/algo=ddpg/her=False/strength=1.0",  # relabelling needs HER
        "reading=relabel-penalty+shared-hparams/algo=ddpg/her=True/strength=1.0"}  # both change DDPG-HER
    assert dirs["relabel-penalty"] & dirs["relabel-penalty+shared-hparams"] == {  # trained once for both studies
        "algo=td3/her=False/strength=1.0", "reading=relabel-penalty/algo=td3/her=True/strength=1.0"}
    for bad in ("relabel-penalty+", "+x", "das3-hill+das3-hill"):
        with pytest.raises(ValueError, match="bad reading"):
            reading_parts(bad)


def test_the_baseline_adopts_the_main_studys_finished_runs_of_the_same_config_and_code(tmp_path: Path) -> None:
    import json

    from armrepro.stages.sensitivity import adopt_runs

    main, sens = tmp_path / "outputs", tmp_path / "outputs" / "sensitivity"
    plan = studies(["shared-hparams"], 2, [1.0])
    runs = list({r.run_dir: r for st in plan for r in _grid(sens, st)}.values())
    main_runs = {r.run_dir.relative_to(main / "runs"): r for st in plan[:1] for r in _grid(main, st)}
    # the main study's own grid (the sweep's every seed) gives its seeds 0 .. n-1 the baseline's config hash
    from armrepro.stages.common import grid_overrides
    from armrepro.study.expand import expand_grid

    whole = {r.run_dir.relative_to(main / "runs"): r.config_hash
             for r in expand_grid("smoke", grid_overrides(main, "smoke", "batched", []))}
    assert len(whole) > len(main_runs) and all(whole[k] == r.config_hash for k, r in main_runs.items())

    def finish(run: RunSpec, chash: str, fp: str, marker: str) -> None:
        run.run_dir.mkdir(parents=True, exist_ok=True)
        (run.run_dir / "done.json").write_text(json.dumps({"config_hash": chash, "code_fingerprint": fp}))
        (run.run_dir / "model.zip").write_text(marker)

    fp = _fingerprint()
    by_rel = {r.run_dir.relative_to(sens / "runs"): r for r in runs}
    keys = sorted(main_runs)  # the baseline's 8 runs, as the main study has them
    assert set(keys) < set(by_rel) and len(keys) == 8
    ok, other_cfg, other_code, kept, crashed = keys[:5]
    finish(main_runs[ok], main_runs[ok].config_hash, fp, "main")
    finish(main_runs[other_cfg], "0" * 16, fp, "main")  # trained with another config: not the same run
    finish(main_runs[other_code], main_runs[other_code].config_hash, "f" * 16, "main")  # other code: neither
    finish(main_runs[kept], by_rel[kept].config_hash, fp, "main")
    finish(by_rel[kept], by_rel[kept].config_hash, fp, "own")  # already finished here: kept
    by_rel[crashed].run_dir.mkdir(parents=True)
    (by_rel[crashed].run_dir / "checkpoint").write_text("crashed")  # unfinished here, finished in the main study
    finish(main_runs[crashed], by_rel[crashed].config_hash, fp, "main")

    adopted = adopt_runs(runs, sens, main, "smoke")
    assert sorted(r.run_dir.relative_to(sens / "runs") for r in adopted) == [ok, crashed]
    assert (by_rel[ok].run_dir / "model.zip").read_text() == "main"
    assert not (by_rel[crashed].run_dir / "checkpoint").exists()
    assert (by_rel[crashed].run_dir / "model.zip").read_text() == "main"
    assert (by_rel[kept].run_dir / "model.zip").read_text() == "own"
    assert not by_rel[other_cfg].run_dir.exists() and not by_rel[other_code].run_dir.exists()
    assert not list((sens / "runs").rglob("*.adopting"))
    # adopted runs are finished for the queue (only the others are trained), and a second call adopts nothing
    queued = {r.run_dir for g in training_queue(list(study_plans(sens, "smoke", "batched", plan).values())) for r in g}
    assert not queued & {r.run_dir for r in adopted} and len(queued) == len(runs) - 3
    assert adopt_runs(runs, sens, main, "smoke") == []
    assert adopt_runs(runs, sens, tmp_path / "absent", "smoke") == []


def _grid(root: Path, st) -> list[RunSpec]:  # noqa: ANN001
    return list(study_plans(root, "smoke", "batched", [st])[st].runs)


def _fingerprint() -> str:
    from armrepro.runs.identity import code_fingerprint

    return code_fingerprint()["id"]


def test_median_interval_order_statistics() -> None:
    x = np.arange(1.0, 33.0)  # 1..32: the 95 % interval of the median is [x_(10), x_(23)]
    assert stats.median_interval(x) == (10.0, 23.0)
    assert stats.median_interval(np.arange(8.0)) == (0.0, 7.0)  # n = 8: k = 1, coverage 99.2 %
    assert stats.median_interval([3.0, 1.0, 2.0]) == (1.0, 3.0)  # n < 6: the range
    assert all(np.isnan(stats.median_interval([np.nan])))
    assert stats.median_interval(np.arange(1.0, 33.0), confidence=0.99)[0] < 10.0


def _eval_runs(rows: list[tuple[str, bool, float, int, float]]) -> pd.DataFrame:
    return pd.DataFrame([{"algo": a, "her": h, "strength": s, "seed": i, "condition": ("DDPG" if a == "ddpg" else "TD3")
                          + ("-HER" if h else ""), "fraction_success": f, "trained": f > 0, "ttt_median": 0.3 if f else np.nan}
                         for a, h, s, i, f in rows])


def test_table_i_cell_and_no_her_success_verdicts() -> None:
    from armrepro.publish import tables
    from armrepro.report.inputs import ReportInputs

    # TD3 at 100 %: 3/8 trained -> Wilson [0.14, 0.69]: the paper's 0.75 is outside -> differs;
    # TD3-HER: 8/8 -> [0.68, 1.00]: 0.94 inside -> agrees
    rows = [("td3", False, 1.0, i, 0.05 if i < 3 else 0.0) for i in range(8)]
    rows += [("td3", True, 1.0, i, 1.0) for i in range(8)]
    runs = _eval_runs(rows)
    runs = runs.reindex(columns=list(dict.fromkeys([*runs.columns, *tables.EVAL_RUN_COLUMNS])))  # as evaluate writes
    curves = pd.DataFrame(columns=tables.EVAL_CURVE_COLUMNS)
    empty = {n: pd.DataFrame(columns=c) for n, c in (("coact_hist", tables.COACT_HIST_COLUMNS),
                                                     ("coact_extremes", tables.COACT_EXTREME_COLUMNS),
                                                     ("coact_nactive", tables.COACT_NACTIVE_COLUMNS))}
    inp = ReportInputs(outputs=Path("."), eval_runs=runs, eval_curves=curves,
                       shrink_runs=pd.DataFrame(columns=tables.SHRINK_RUN_COLUMNS), **empty)
    cells = why.study_cells(inp)
    t = cells["Table I: TD3, 100 % (paper 24/32)"]
    assert t.text.startswith("3/8 [0.14, 0.69]") and t.verdict == claims.DIFFERS
    assert cells["Table I: TD3-HER, 100 % (paper 30/32)"].verdict == claims.AGREES
    s = cells["final success without HER: TD3, 100 % (paper ≈ 0.10)"]
    assert s.text.startswith("0.00 [0.00, 0.05] (n=8)") and s.verdict == claims.AGREES  # |0 - 0.1| <= 0.1
    assert cells["final time to target: TD3-HER, 100 % (paper ≈ 0.3 s)"].verdict == claims.AGREES
    assert not any("50 %" in k for k in cells if not k.startswith("claim: "))  # no runs at 50 %: no rows
    # every claim of the claims table is a row: the detailed ones above once, the others as "claim: ..."
    names = [c.claim for c in claims.evaluate_claims(inp)]
    for prefix in why.DETAILED_CLAIMS:
        assert any(n.startswith(prefix) for n in names), prefix  # the list follows the claims table
    other = [n for n in names if not n.startswith(why.DETAILED_CLAIMS)]
    assert other and len([k for k in cells if k.startswith("claim: ")]) == len(other)
    trained = next(v for k, v in cells.items() if k.startswith("claim: controllers successfully trained without HER"))
    assert trained.text.startswith("3/8") and trained.verdict == claims.AGREES  # paper 67/128 = 0.52 inside [0.14, 0.69]


@pytest.mark.parametrize("row, short", [
    ("claim: controllers successfully trained without HER (both strengths) (0.52 (§III.A))",
     "claim: controllers successfully trained without HER (both strengths)"),
    ('claim: failed controllers stay still (still (§IV.A, Fig 5C): "remain nearly motionless (Figure 5c).")',
     "claim: failed controllers stay still"),
    ("Table I: TD3, 100 % (paper 24/32)", "Table I: TD3, 100 %"),
    ("mode of coactive muscles", "mode of coactive muscles"),  # no paper part: unchanged
    ("(only a parenthesis)", "(only a parenthesis)"),  # nothing before it: unchanged
    ("unbalanced x)", "unbalanced x)"),
])
def test_short_row_drops_only_the_final_paper_part(row: str, short: str) -> None:
    assert why.short_row(row) == short


def _block(lines: list[str], key: str) -> list[str]:
    """The explanation of one row: its line and the sub-bullets of the readings that agree there."""
    i = next(i for i, line in enumerate(lines) if key in line)
    out = [lines[i]]
    for line in lines[i + 1:]:
        if not line.startswith("  - "):
            break
        out.append(line)
    return out


def test_explanations_name_the_fix_and_its_cost() -> None:
    A, D = claims.AGREES, claims.DIFFERS
    base = StudyResult("baseline", 32, {"ttt": Cell("0.15 s", D), "table (paper 31/32)": Cell("30/32", A), "coact": Cell("4", D)})
    fast = StudyResult("joint-damping", 32, {"ttt": Cell("0.28 s", A), "table (paper 31/32)": Cell("10/32", D), "coact": Cell("4", D)})
    noise = StudyResult("action-noise", 32, {"ttt": Cell("0.31 s", A), "table (paper 31/32)": Cell("31/32", A), "coact": Cell("3", A)})
    lines = why.explanations([StudyResult("main study (256 runs)", 256, {}), base, fast, noise])
    ttt = _block(lines, "**ttt**")
    # the lost row by its short label (the table gives its paper value); one sub-bullet per reading
    assert "  - `joint-damping`: 0.28 s; but it breaks: table" in ttt
    assert "  - `action-noise`: 0.31 s; no agreeing row lost" in ttt
    coact = _block(lines, "**coact**")
    assert "joint-damping" not in "\n".join(coact) and "action-noise" in "\n".join(coact)
    assert not any("**table" in l for l in lines)  # the baseline agrees there
    rank = why.ranking([base, fast, noise])
    assert list(rank["study"]) == ["action-noise", "baseline", "joint-damping"]
    assert why.section(None, None)[2].startswith("Not available: the sensitivity stage did not run")  # type: ignore[arg-type]


def test_extra_training_classes_and_pick() -> None:
    runs = _eval_runs([("td3", False, 1.0, i, f) for i, f in enumerate([0.0, 0.02, 0.95, 0.0, 0.5, 0.0])]
                      + [("td3", True, 0.5, 0, 0.0)])
    assert list(xt.classify(runs, 0.9)) == ["failed", "borderline", "", "failed", "borderline", "failed", "failed"]
    picked = xt.pick(runs, 0.9, 2)
    got = sorted(zip(picked["her"], picked["class"], picked["seed"]))
    assert got == [(False, "borderline", 1), (False, "borderline", 4), (False, "failed", 0), (False, "failed", 3),
                   (True, "failed", 0)]


def test_extra_dir_mirrors_the_run_under_the_extra_root() -> None:
    from armrepro.study.expand import expand_grid

    run: RunSpec = expand_grid("smoke", ["backend=batched", "out_root=outputs/runs/smoke", "seed=1",
                                         "algo=td3", "her=true", "strength=1.0"])[0]
    assert xt.extra_dir(run, "smoke") == Path("outputs/runs/smoke-extra/batched/algo=td3/her=True/strength=1.0/seed=1")


def test_movement_window_keeps_steps_up_to_the_time_to_target() -> None:
    from armrepro.stages.coactivation import movement_mask

    steps = pd.DataFrame({"reach": [0] * 4 + [1] * 4, "step": [1, 2, 3, 4] * 2,
                          "t": [0.02, 0.04, 0.06, 0.08] * 2})
    reaches = pd.DataFrame({"reach": [0, 1], "success": [True, False], "time_to_target": [0.04, np.nan]})
    assert movement_mask(steps, reaches).tolist() == [True, True, False, False, True, True, True, True]
    start = pd.DataFrame({"reach": [0], "success": [True], "time_to_target": [0.0]})  # started inside
    assert not movement_mask(steps[steps["reach"] == 0], start).any()


def test_combination_study_supersedes_its_single_reading_and_is_reported_beside_the_main_study() -> None:
    from armrepro.publish import tables
    from armrepro.report.inputs import ReportInputs
    from armrepro.stages import sensitivity

    assert sensitivity.combination_study([]) is None and sensitivity.combination_study(["baseline"]) is None
    combo = sensitivity.combination_study(["joint-damping", "action-noise", "action-noise"])
    assert combo is not None and combo.name == "combination action-noise+joint-damping"
    assert combo.overrides == ("reading=[action-noise,joint-damping]",)  # the whole grid: no seed or strength
    # a one-reading combination has that reading's study directory (the whole grid supersedes its subset)
    plan = sensitivity.studies(["joint-damping", "action-noise"], 2, [1.0])
    one = sensitivity.combination_study(["joint-damping"])
    dirs = {st.name: sensitivity._study_dir("outputs/sensitivity", "smoke", "batched", st) for st in [*plan, one]}
    assert dirs["joint-damping"] == dirs["combination joint-damping"] != dirs["action-noise"]

    def inputs(k_td3: int) -> ReportInputs:
        rows = [("td3", False, 1.0, i, 0.5 if i < k_td3 else 0.0) for i in range(8)]
        runs = _eval_runs(rows)
        empty = {n: pd.DataFrame(columns=c) for n, c in (("coact_hist", tables.COACT_HIST_COLUMNS),
                                                         ("coact_extremes", tables.COACT_EXTREME_COLUMNS),
                                                         ("coact_nactive", tables.COACT_NACTIVE_COLUMNS))}
        return ReportInputs(outputs=Path("."), eval_runs=runs, eval_curves=pd.DataFrame(columns=tables.EVAL_CURVE_COLUMNS),
                            shrink_runs=pd.DataFrame(columns=tables.SHRINK_RUN_COLUMNS), **empty)

    A, D = claims.AGREES, claims.DIFFERS
    main = StudyResult("main study (8 runs)", 8, {"Table I": Cell("2/8", D), "ttt": Cell("0.15 s", D), "x": Cell("1", A)})
    comb = StudyResult("combination a+b", 8, {"Table I": Cell("6/8", A), "ttt": Cell("0.15 s", D), "x": Cell("2", D)})
    lines = why.combination_lines(inputs(2), [main, comb], {"name": "combination a+b", "combination": True}, inputs(6))
    text = "\n".join(lines)
    assert "agrees with the paper on 1 of the 3 rows both studies measure; the main study (the current default) on 1" in text
    assert "It brings into agreement: Table I." in text and "It loses: x." in text
    row = next(l for l in text.splitlines() if l.startswith("| 100 %") and "| TD3 " in l)  # the Table I row
    assert [c.strip()[:5] for c in row.strip("|").split("|")] == ["100 %", "TD3", "2/8 [", "6/8 [", "24/32"]
    assert "Not trained" in why.combination_lines(inputs(2), [main], None, None)[2]
    assert "For scale" not in text  # no baseline column: no scale
    # the scale: the sensitivity baseline (same code as the main study, fewer seeds) against the main study
    base = StudyResult("baseline", 4, {"Table I": Cell("1/4", A), "ttt": Cell("0.14 s", D), "x": Cell("1", A),
                                       "y": Cell("no data", claims.NA)})
    scale = "\n".join(why.combination_lines(inputs(2), [main, base, comb], {"name": "combination a+b"}, inputs(6)))
    assert ("`baseline` (4 runs, the same code and reading as the main study, fewer seeds) agrees on 2 of the 3 rows "
            "both measure, the main study on 1; their verdicts differ on 1 rows") in scale


def test_studies_of_other_strengths_are_compared_like_with_like() -> None:
    """A baseline that also covers 50 % (a larger budget for some reading) is ranked and compared with a
    100 %-only reading on its 100 % runs, and the pooled rows (failure mode) are given per strength."""
    from armrepro.analysis import behaviour
    from armrepro.publish import tables
    from armrepro.report.inputs import ReportInputs

    def inputs(rows: list[tuple[str, bool, float, int, float]]) -> ReportInputs:
        runs = _eval_runs(rows)
        runs = runs.reindex(columns=list(dict.fromkeys([*runs.columns, *tables.EVAL_RUN_COLUMNS])))
        behav = runs[["algo", "her", "strength", "seed", "condition", "fraction_success"]].copy()
        # every untrained controller parks at 100 %, none at 50 % (moving but missing there)
        behav["label"] = [behaviour.PARKED if s == 1.0 else "moving but missing" for s in behav["strength"]]
        empty = {n: pd.DataFrame(columns=c) for n, c in (("coact_hist", tables.COACT_HIST_COLUMNS),
                                                         ("coact_extremes", tables.COACT_EXTREME_COLUMNS),
                                                         ("coact_nactive", tables.COACT_NACTIVE_COLUMNS))}
        return ReportInputs(outputs=Path("."), eval_runs=runs, eval_curves=pd.DataFrame(columns=tables.EVAL_CURVE_COLUMNS),
                            shrink_runs=pd.DataFrame(columns=tables.SHRINK_RUN_COLUMNS),
                            behav_runs=behav.reindex(columns=tables.BEHAV_RUN_COLUMNS), **empty)

    # baseline: TD3 2/8 trained at 100 % (paper 24/32: differs), 8/8 at 50 % (paper 25/32: agrees)
    base_rows = [("td3", False, 1.0, i, 0.05 if i < 2 else 0.0) for i in range(8)]
    base_rows += [("td3", False, 0.5, i, 0.05) for i in range(8)]
    # the reading: 100 % only, TD3 6/8 trained (agrees)
    read_rows = [("td3", False, 1.0, i, 0.05 if i < 6 else 0.0) for i in range(8)]
    base_inp, read_inp = inputs(base_rows), inputs(read_rows)

    only = why.restrict(base_inp, [1.0])
    assert set(only.eval_runs["strength"]) == {1.0} and set(only.behav_runs["strength"]) == {1.0}
    assert len(only.eval_runs) == 8 and len(base_inp.eval_runs) == 16  # the original is left alone
    assert why.strengths_of(base_inp) == [1.0, 0.5]

    base_cells = why.study_cells(base_inp)
    still = [k for k in base_cells if k.startswith("untrained controllers holding the hand still")]
    assert sorted(still) == sorted(f"untrained controllers holding the hand still, {p} (paper: \"nearly motionless\")"
                                   for p in ("100 %", "50 %"))
    assert base_cells[still[0] if "100 %" in still[0] else still[1]].text.startswith("6/6")  # parked at 100 %

    base = StudyResult("baseline", 16, base_cells, base_inp)
    reading = StudyResult("joint-damping", 8, why.study_cells(read_inp), read_inp)
    main = StudyResult("main study (16 runs)", 16, base_cells, base_inp)
    assert why.common_strengths([main, base, reading]) == [1.0]
    rank = why.ranking([main, base, reading]).set_index("study")
    # both counted on the same rows (the 100 % ones), though the baseline has 50 % rows too
    n = rank[["agrees", "differs", "n/a"]].sum(axis=1)
    assert n["baseline"] == n["joint-damping"] == len(why.study_cells(only))
    assert rank.loc["baseline", "runs"] == 16  # its runs column counts all its runs
    lines = why.explanations([main, base, reading])
    td3 = "\n".join(_block(lines, "**Table I: TD3, 100 %**"))
    assert "`joint-damping`: 6/8" in td3
    assert not any("50 %" in l.split("**")[1] for l in lines if l.startswith("- **Table I"))  # 50 %: baseline agrees


@pytest.mark.parametrize("readings, message", [
    (["relabel-penalty+shared-hparmas"], "unknown reading 'shared-hparmas' (did you mean 'shared-hparams'?)"),
    (["relabel-penalty+relabel-penalty"], "bad reading 'relabel-penalty+relabel-penalty'"),
])
def test_the_stage_names_a_bad_part_of_readings_studied_together(readings: list[str], message: str,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from armrepro.stages import sensitivity

    with pytest.raises(SystemExit):
        sensitivity.main(["--n-seeds", "0", "--readings", *readings])
    assert message in capsys.readouterr().err


def test_each_studys_budget_is_read_from_its_own_overrides() -> None:
    """why.md names every study's seeds and strengths (studies of later stage runs have their own budgets)."""
    assert why.study_budget(["seed=range(0,16)", "strength=1.0,0.5"]) == "16 seeds at 50 %, 100 %"
    assert why.study_budget(["seed=range(0,8)", "strength=1.0", "reading=[das3-hill]"]) == "8 seeds at 100 %"
    assert why.study_budget(["reading=[reward-replace]"]) == "the profile's whole grid"
    joined = [{"overrides": ["seed=range(0,8)", "strength=0.5"]}, {"overrides": ["seed=range(0,16)", "strength=1.0"]}]
    assert why.study_budget(["strength=0.5,1.0"], joined) == "8 seeds at 50 % and 16 seeds at 100 %"
    assert why.study_budget(["seed=range(0,8)", "strength=0.5,1.0"], [  # same seeds: one grid
        {"overrides": ["seed=range(0,8)", "strength=1.0"]}, {"overrides": ["seed=range(0,8)", "strength=0.5"]}]
    ) == "8 seeds at 50 %, 100 %"


def test_readings_alone_get_their_budget_and_no_baseline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--alone: the factorial's cells filled in without training a baseline beside them (the main study is theirs)."""
    from armrepro.stages import sensitivity

    alone = sensitivity.parse_more(["euler-single-step=16@0.5,1.0", "reward-entry=16"])
    plan = {s.name: s.overrides for s in sensitivity.alone_studies(alone, [0.5])}
    assert plan == {"euler-single-step": ("seed=range(0,16)", "strength=0.5,1.0", "reading=[euler-single-step]"),
                    "reward-entry": ("seed=range(0,16)", "strength=0.5", "reading=[reward-entry]")}
    assert "baseline" not in plan
    with pytest.raises(SystemExit):  # one study per reading and stage run
        sensitivity.main(["--n-seeds", "8", "--readings", "reward-entry", "--alone", "reward-entry=16",
                          "--root", str(tmp_path)])
    assert "in both --readings and --alone" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sensitivity.main(["--n-seeds", "0", "--alone", "euler-single-step=0", "--root", str(tmp_path)])
    assert "bad --alone budget" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # refused before anything is written
