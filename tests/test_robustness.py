"""The robustness stage: sequence seeds, the at-start logic, the cell aggregation, and the stage end to end."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers import smoke, write_study_plan

from armrepro.arm import ArmParams, hand_point
from armrepro.config import env_kwargs
from armrepro.publish import tables
from armrepro.runs.schedule import eval_seed
from armrepro.stages.robustness import SEQUENCE_TAG, cells, main_evaluation, sequence_row, sequence_seed
from armrepro.task import ArmReachEnv

REPO = Path(__file__).resolve().parents[1]
P = ArmParams()
L1, L2 = P.upper_arm_length, P.endpoint_from_elbow
TRAINER_TAGS = (0xB1, 0xB2, 0xB3, 0xB4, 0xB5)  # armrepro.batched.trainer's per-seed stream tags


# --- sequence seeds -----------------------------------------------------------------------------
def test_sequence_seeds_are_deterministic_and_pinned() -> None:
    assert sequence_seed(3, 2) == sequence_seed(3, 2)
    # pinned: a change of the tag or the derivation changes every robustness result
    assert (sequence_seed(0, 0), sequence_seed(3, 2)) == (415067520, 3495204122)
    assert sequence_seed(3, 2) == int(np.random.SeedSequence([3, SEQUENCE_TAG, 2]).generate_state(1)[0])
    with pytest.raises(ValueError):
        sequence_seed(0, -1)


def test_sequence_seeds_are_apart_from_each_other_the_evaluation_and_the_training_streams() -> None:
    ours = {sequence_seed(s, j) for s in range(32) for j in range(10)}
    assert len(ours) == 32 * 10
    others = {eval_seed(s) for s in range(32)} | set(range(32))  # main evaluation; training env (seed itself)
    others |= {int(np.random.SeedSequence([s, t]).generate_state(1)[0]) for s in range(32) for t in TRAINER_TAGS}
    assert not ours & others
    assert SEQUENCE_TAG not in (0xE7A1, *TRAINER_TAGS)  # a trailing 0 adds nothing: sequence 0 = [s, TAG]


def test_sequence_zero_has_other_targets_than_the_main_evaluation() -> None:
    env = ArmReachEnv(**env_kwargs(smoke()))
    for s in range(4):
        main = [env.reset(seed=eval_seed(s), options={"hard": True})[0]["desired_goal"]]
        main += [env.reset()[0]["desired_goal"] for _ in range(4)]
        ours = [env.reset(seed=sequence_seed(s, 0), options={"hard": True})[0]["desired_goal"]]
        ours += [env.reset()[0]["desired_goal"] for _ in range(4)]
        assert not np.any(np.all(np.isclose(np.array(main), np.array(ours)), axis=1)), s


# --- one sequence's row on a crafted reach table -------------------------------------------------
def _reach(start_deg: tuple[float, float], offset: float, success: bool, ttt: float) -> dict[str, Any]:
    """A reach row whose target lies ``offset`` m from the hand at the start posture (along x)."""
    q1, q2 = np.radians(start_deg)
    hx, hy = hand_point(L1, L2, float(np.float32(q1)), float(np.float32(q2)))
    return {"success": success, "time_to_target": ttt, "start_q1": q1, "start_q2": q2,
            "target_x": hx + offset, "target_y": hy, "radius": 0.075}


def test_a_sequence_row_counts_start_inside_and_successes_at_t0() -> None:
    reaches = pd.DataFrame([
        _reach((40, 60), 0.0, True, 0.0),      # on the hand, held: a success at t = 0
        _reach((50, 70), 0.074, True, 0.3),    # started inside (7.4 cm < 7.5), left and came back: counts
        _reach((30, 80), 0.076, True, 0.4),    # started just outside: a real acquisition
        _reach((60, 40), 0.20, False, math.nan),
        _reach((45, 45), 0.01, False, math.nan),  # started inside, drifted out: no success
    ])
    row = sequence_row(reaches, L1, L2)
    assert row == {"n_reaches": 5, "fraction_success": 0.6, "n_success": 3, "trained": True, "n_start_inside": 3,
                   "n_success_from_inside": 1, "trained_excluding_inside": True}
    only_t0 = sequence_row(reaches.iloc[[0, 3, 4]], L1, L2)
    got = (only_t0["trained"], only_t0["trained_excluding_inside"], only_t0["n_success_from_inside"])
    assert got == (True, False, 1)
    none = sequence_row(reaches.iloc[[3]], L1, L2)
    assert (none["trained"], none["trained_excluding_inside"], none["n_start_inside"]) == (False, False, 0)


# --- the cell aggregation on crafted sequence and main-evaluation tables ---------------------------
A = ("td3", False, 1.0, "TD3")
B = ("ddpg", False, 0.5, "DDPG")
#: (cell, seed) -> (trained per sequence, trained without successes at t = 0 per sequence)
PATTERN = {
    (A, 0): ("TTTT", "TTTT"),
    (A, 1): ("FTFT", "FTFF"),  # sequence 3: only a success at t = 0
    (A, 2): ("FFFT", "FFFF"),
    (B, 0): ("FFFF", "FFFF"),
    (B, 1): ("FFFF", "FFFF"),
}


def _key(cell: tuple, seed: int) -> dict[str, Any]:
    return {"algo": cell[0], "her": cell[1], "strength": cell[2], "seed": seed, "condition": cell[3]}


def _sequences() -> pd.DataFrame:
    rows = [{**_key(c, s), "sequence": j, "trained": t == "T", "trained_excluding_inside": x == "T"}
            for (c, s), (tr, ex) in PATTERN.items() for j, (t, x) in enumerate(zip(tr, ex))]
    return pd.DataFrame(rows)


def _curve_trained() -> pd.DataFrame:
    trained = {(A, 0): True, (A, 1): False, (A, 2): True, (B, 0): False, (B, 1): False}
    return pd.DataFrame([{**_key(c, s), "trained": t} for (c, s), t in trained.items()])


def _eval_tables() -> tuple[pd.DataFrame, pd.DataFrame]:
    """The evaluate stage's runs (A: all trained; B: none) and reaches (A seed 1: only a success at t = 0)."""
    runs = pd.DataFrame([{**_key(c, s), "trained": c == A} for (c, s) in PATTERN])
    ttt = {(A, 0): [0.0, 0.3], (A, 1): [0.0], (A, 2): [0.5]}  # successes' times to target
    rows = []
    for (c, s) in PATTERN:
        ok = ttt.get((c, s), [])
        for r, t in enumerate(ok + [math.nan, math.nan]):
            rows.append({**_key(c, s), "reach": r, "success": r < len(ok), "time_to_target": t})
    return runs, pd.DataFrame(rows)


def _row(table: pd.DataFrame, cell: tuple) -> pd.Series:
    return table[(table["algo"] == cell[0]) & (table["strength"] == cell[2])].iloc[0]


def test_cells_aggregate_the_sequences_and_the_main_evaluation() -> None:
    ev_runs, ev_reaches = _eval_tables()
    table = cells(_sequences(), main_evaluation(_curve_trained(), ev_runs, ev_reaches))
    assert list(table.columns) == tables.ROBUST_CELL_COLUMNS and len(table) == 2
    a = _row(table, A)
    # trained per sequence: 1, 2, 1, 3 of 3 runs; without successes at t = 0: 1, 2, 1, 1
    assert (a["n_runs"], a["n_sequences"]) == (3, 4)
    assert a["trained_fraction_mean"] == pytest.approx(7 / 12)
    assert (a["trained_fraction_min"], a["trained_fraction_max"]) == pytest.approx((1 / 3, 1.0))
    # numpy's linear percentiles of (1/3, 1/3, 2/3, 1): position 0.075 and 2.925
    assert a["trained_fraction_p025"] == pytest.approx(1 / 3)
    assert a["trained_fraction_p975"] == pytest.approx(2 / 3 + 0.925 / 3)
    assert a["trained_fraction_excl_inside_mean"] == pytest.approx(5 / 12)
    assert a["trained_fraction_excl_inside_max"] == pytest.approx(2 / 3)
    assert a["trained_fraction_excl_inside_p975"] == pytest.approx(1 / 3 + 0.925 / 3)
    assert (a["n_runs_always_trained"], a["n_runs_never_trained"]) == (1, 0)
    # main evaluation: the evaluate stage says 3/3 trained (the curve said 2), seed 1 only at t = 0
    assert (a["single_trained"], a["single_source"]) == (3, "evaluate")
    assert a["single_trained_only_at_start"] == 1 and a["single_share_only_at_start"] == pytest.approx(1 / 3)
    b = _row(table, B)
    assert (b["trained_fraction_mean"], b["trained_fraction_max"], b["n_runs_never_trained"]) == (0.0, 0.0, 2)
    assert b["single_trained"] == 0 and b["single_trained_only_at_start"] == 0
    assert math.isnan(b["single_share_only_at_start"])  # no trained run to take a share of


def test_cells_without_the_evaluate_stage_use_the_learning_curves() -> None:
    a = _row(cells(_sequences(), main_evaluation(_curve_trained(), None, None)), A)
    assert (a["single_trained"], a["single_source"]) == (2, "learning_curve")
    assert math.isnan(a["single_trained_only_at_start"]) and math.isnan(a["single_share_only_at_start"])
    ev_runs, ev_reaches = _eval_tables()
    part = ev_runs[ev_runs["seed"] != 2]  # the evaluate stage lacks one run: its curve decides it
    a = _row(cells(_sequences(), main_evaluation(_curve_trained(), part, ev_reaches)), A)
    assert (a["single_trained"], a["single_source"]) == (3, "evaluate+learning_curve")
    assert math.isnan(a["single_trained_only_at_start"])


# --- the stage end to end on smoke runs ------------------------------------------------------------
GRID = ["--backend", "batched", "--override", "algo=td3", "--override", "her=false", "--override", "strength=1.0"]


@pytest.fixture(scope="module")
def smoke_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(outputs root with one condition of 2 smoke seeds trained together by the batched backend, params file)."""
    from armrepro.runs.driver import condition_configs, train_runs

    base = tmp_path_factory.mktemp("robustness")
    train_runs(condition_configs(smoke("algo=td3", "her=false", "backend=batched",
                                       f"out_root={base / 'outputs' / 'runs' / 'smoke'}")))
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params.update(profile="smoke", backend="batched")
    params["workers"]["jobs"] = 1
    params["evaluate"]["n-reaches"] = 4
    params["robustness"].update({"n-sequences": 3, "n-reaches": 4})
    (base / "params.yaml").write_text(yaml.safe_dump(params))
    write_study_plan(base / "outputs", "smoke", "batched", *GRID[3::2])  # its sweep's plan (GRID's overrides)
    return base / "outputs", base / "params.yaml"


class _StartFlags:
    """A stand-in reach log that keeps whether each reach started in the target (its t = 0 sample)."""

    def __init__(self) -> None:
        self.start: list[bool] = []

    def add_step(self, **kw: Any) -> None:
        if kw["step"] == 0:
            self.start.append(bool(kw["in_target"]))

    def end_reach(self, **kw: Any) -> None:
        pass


def test_the_stage_on_smoke_runs(smoke_study: tuple[Path, Path], tmp_path: Path) -> None:
    from armrepro.runs import load_controller
    from armrepro.runs.evaluation import run_reaches
    from armrepro.runs.identity import run_dir_of
    from armrepro.stages import evaluate, robustness

    src, params = smoke_study
    outputs = tmp_path / "outputs"
    shutil.copytree(src / "runs", outputs / "runs")
    args = ["--params", str(params), "--outputs", str(outputs), *GRID]
    evaluate.main(args)
    robustness.main(args)
    study = outputs / "smoke" / "batched"
    seqs = pd.read_csv(study / "robustness" / "sequences.csv")
    assert list(seqs.columns) == tables.ROBUST_SEQUENCE_COLUMNS and len(seqs) == 2 * 3
    assert [sequence_seed(s, j) for s, j in zip(seqs["seed"], seqs["sequence"])] == list(seqs["sequence_seed"])
    assert (seqs["n_reaches"] == 4).all() and (seqs["trained"] == (seqs["n_success"] > 0)).all()
    assert (seqs["n_success_from_inside"] <= seqs["n_success"]).all()
    assert (seqs["trained_excluding_inside"] == (seqs["n_success"] > seqs["n_success_from_inside"])).all()

    # a sequence of the batched pass is the per-run evaluation (SB3 predict) with its seed
    cfg = smoke("algo=td3", "her=false", "backend=batched", "seed=1", f"out_root={outputs / 'runs' / 'smoke'}")
    model, env = load_controller(run_dir_of(cfg)), ArmReachEnv(**env_kwargs(cfg, target_radius=0.075))
    flags = _StartFlags()
    ref = run_reaches(lambda o: model.predict(o, deterministic=True)[0], env, 4, sequence_seed(1, 2), log=flags)
    got = seqs[(seqs["seed"] == 1) & (seqs["sequence"] == 2)].iloc[0]
    assert got["n_success"] == int(ref["success"].sum())
    assert got["n_start_inside"] == sum(flags.start)  # the geometric test is the env's own flag
    assert got["n_success_from_inside"] == int((ref["success"] & (ref["time_to_target"] == 0.0)).sum())
    # ... and sequence 0 is not the main evaluation's sequence
    main = pd.read_csv(study / "eval" / "reaches.csv")
    seq0 = run_reaches(lambda o: model.predict(o, deterministic=True)[0], env, 4, sequence_seed(1, 0))
    assert not np.allclose(main.loc[main["seed"] == 1, "target_x"].to_numpy(), seq0["target_x"].to_numpy())

    cell = pd.read_csv(study / "robustness" / "cells.csv")
    assert len(cell) == 1 and cell["n_runs"].iloc[0] == 2 and cell["n_sequences"].iloc[0] == 3
    ev = pd.read_csv(study / "eval" / "runs.csv")
    assert cell["single_trained"].iloc[0] == int(ev["trained"].sum()) and cell["single_source"].iloc[0] == "evaluate"
    assert cell["single_trained_only_at_start"].notna().all()
    assert cell["trained_fraction_mean"].iloc[0] == pytest.approx(seqs.groupby("sequence")["trained"].mean().mean())
    meta = json.loads((study / "robustness" / "meta.json").read_text())
    assert (meta["n_sequences"], meta["n_reaches"], meta["radius"], meta["evaluated_runs"]) == (3, 4, 0.075, 2)
    assert meta["main_trained_from"] == "evaluate"

    # without the evaluate stage's tables: the learning curves decide "trained"; the sequences are the same
    shutil.rmtree(study / "eval")
    robustness.main(args)
    pd.testing.assert_frame_equal(pd.read_csv(study / "robustness" / "sequences.csv"), seqs)
    again = pd.read_csv(study / "robustness" / "cells.csv")
    assert again["single_source"].iloc[0] == "learning_curve" and again["single_trained_only_at_start"].isna().all()
    assert again["single_trained"].iloc[0] == cell["single_trained"].iloc[0]  # the curve's final point agrees

    _check_report_section(study)

    # a damaged controller stops the stage, naming it; with --allow-bad-inputs it is skipped and counted
    model_zip = run_dir_of(cfg) / "model.zip"
    model_zip.write_bytes(model_zip.read_bytes()[:100])
    with pytest.raises(SystemExit) as exc:
        robustness.main(args)
    assert "algo=td3/her=False/strength=1.0/seed=1" in str(exc.value.code) and "model.zip" in str(exc.value.code)
    robustness.main([*args, "--allow-bad-inputs"])
    assert len(pd.read_csv(study / "robustness" / "sequences.csv")) == 3
    meta = json.loads((study / "robustness" / "meta.json").read_text())
    assert meta["n_bad_inputs"] == 1 and meta["evaluated_runs"] == 1


def _check_report_section(study: Path) -> None:
    from armrepro.report.document import _robustness
    from armrepro.report.inputs import OPTIONAL_TABLES, ReportInputs, read_meta, read_table

    frames = {k: read_table(study / p.relative_to("outputs"), c, s) for k, (p, c, s) in OPTIONAL_TABLES.items()
              if k.startswith("robust")}
    empty = pd.DataFrame()
    base: dict[str, Any] = {"outputs": study, "eval_runs": empty, "eval_curves": empty, "shrink_runs": empty,
                            "coact_hist": empty, "coact_extremes": empty, "coact_nactive": empty}
    inp = ReportInputs(**base, **frames, robust_meta=read_meta(study / "robustness" / "meta.json"))
    text = re.sub(r" +", " ", "\n".join(_robustness(inp)))
    assert text.startswith('## How robust is "trained"? (Table I over independent target sequences)')
    k = int(frames["robust_cells"]["single_trained"].iloc[0])
    assert f"| 100 % | TD3 | 0.75 (24/32) | {k}/2 |" in text  # the paper's Table I: 0.75 of 32
    assert "over 3 sequences" in text
    missing = "\n".join(_robustness(ReportInputs(**base)))
    assert "The robustness stage was not run" in missing


def test_the_stage_turned_off_writes_empty_tables_and_the_report_says_so(smoke_study: tuple[Path, Path],
                                                                         tmp_path: Path, capsys) -> None:
    """--n-sequences 0 (the quick default in params.yaml) evaluates nothing; -1 is refused."""
    import types

    from armrepro.report import document
    from armrepro.stages import robustness

    src, params = smoke_study
    outputs = tmp_path / "outputs"
    shutil.copytree(src / "runs", outputs / "runs")
    args = ["--params", str(params), "--outputs", str(outputs), *GRID]
    robustness.main([*args, "--n-sequences", "0"])
    out = outputs / "smoke" / "batched" / "robustness"
    assert list(pd.read_csv(out / "sequences.csv").columns) == tables.ROBUST_SEQUENCE_COLUMNS
    assert pd.read_csv(out / "sequences.csv").empty and pd.read_csv(out / "cells.csv").empty
    meta = json.loads((out / "meta.json").read_text())
    assert meta["off"] is True and meta["n_sequences"] == 0 and meta["evaluated_runs"] == 0
    assert "robustness: off" in capsys.readouterr().out
    text = "\n".join(document._robustness(types.SimpleNamespace(robust_meta=meta, robust_cells=pd.DataFrame())))
    assert "is off in this study" in text and "robustness.n-sequences=10" in text
    with pytest.raises(SystemExit) as exc:
        robustness.main([*args, "--n-sequences", "-1"])
    assert exc.value.code not in (0, None)
