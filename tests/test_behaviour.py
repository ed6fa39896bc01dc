"""The failure-mode classifier (armrepro.analysis.behaviour) on crafted evaluation trajectories."""

from __future__ import annotations

import json
import re
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from armrepro.arm import ArmParams, endpoint
from armrepro.arm.params import MUSCLE_NAMES
from armrepro.analysis.behaviour import (MISSING, MOTIONLESS, PARKED, REACHING, BehaviourRule, hand_paths, on_stop,
                                summarise)

P = ArmParams()
Q_MIN, Q_MAX = P.q_min, P.q_max


def evaluation(paths: list[np.ndarray], success: list[bool], exc: float = 0.0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Step and reach tables of reaches whose joint angles [rad] follow ``paths`` (each (n, 2))."""
    rows = []
    for r, q in enumerate(paths):
        hand = endpoint(P, q)
        for k in range(len(q)):
            row = {"reach": r, "step": k, "q1": q[k, 0], "q2": q[k, 1], "hand_x": hand[k, 0], "hand_y": hand[k, 1]}
            row.update({f"exc_{m}": exc for m in MUSCLE_NAMES})
            rows.append(row)
    reaches = pd.DataFrame({"reach": range(len(paths)), "success": success})
    return pd.DataFrame(rows), reaches


def still(q_deg: tuple[float, float], n: int = 51) -> np.ndarray:
    return np.tile(np.radians(q_deg), (n, 1))


def line(a_deg: tuple[float, float], b_deg: tuple[float, float], n: int = 51) -> np.ndarray:
    return np.radians(np.linspace(a_deg, b_deg, n))


def test_hand_path_of_a_straight_joint_move_is_its_arc_length() -> None:
    # the elbow alone moves 30 deg: the hand travels an arc of radius L2e
    steps, _ = evaluation([line((0.0, 60.0), (0.0, 90.0))], [False])
    assert hand_paths(steps)[0] == pytest.approx(P.endpoint_from_elbow * math.radians(30.0), rel=1e-3)


def test_on_stop_marks_either_joint_at_either_limit() -> None:
    q = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, Q_MAX[1]], [Q_MAX[0] - 1e-7, 0.5]])
    np.testing.assert_array_equal(on_stop(q, Q_MIN, Q_MAX), [True, False, True, True])


def test_a_controller_that_acquires_its_targets_is_reaching() -> None:
    steps, reaches = evaluation([line((30, 30), (60, 80))] * 10, [True] * 9 + [False], exc=0.2)
    s = summarise(steps, reaches, Q_MIN, Q_MAX)
    assert s["label"] == REACHING and s["success"] == 0.9 and s["mean_excitation"] == pytest.approx(0.2)


def test_a_still_hand_on_the_corner_is_parked_on_a_stop() -> None:
    steps, reaches = evaluation([still((140.0, 0.0))] * 5, [False] * 5, exc=0.01)
    s = summarise(steps, reaches, Q_MIN, Q_MAX)
    assert s["label"] == PARKED and s["stop_share"] == 1.0 and s["path_per_reach"] == 0.0
    assert (s["final_q1_deg"], s["final_q2_deg"]) == pytest.approx((140.0, 0.0))


def test_a_still_hand_inside_the_workspace_is_motionless_even_with_chance_successes() -> None:
    steps, reaches = evaluation([still((50.0, 60.0))] * 10, [True] + [False] * 9)
    s = summarise(steps, reaches, Q_MIN, Q_MAX)
    assert s["label"] == MOTIONLESS and s["stop_share"] == 0.0 and s["success"] == 0.1


def test_a_moving_hand_that_misses_is_moving_but_missing() -> None:
    steps, reaches = evaluation([line((30, 30), (100, 120))] * 4, [False, True, False, False])
    assert summarise(steps, reaches, Q_MIN, Q_MAX)["label"] == MISSING


def test_the_thresholds_decide_the_label() -> None:
    # a 1 cm drift per reach: still under the default 2 cm, moving under a 5 mm threshold
    drift = line((60.0, 60.0), (60.0, 60.0 + math.degrees(0.01 / P.endpoint_from_elbow)))
    steps, reaches = evaluation([drift] * 3, [False] * 3)
    assert summarise(steps, reaches, Q_MIN, Q_MAX)["label"] == MOTIONLESS
    assert summarise(steps, reaches, Q_MIN, Q_MAX, BehaviourRule(still_path=0.005))["label"] == MISSING


def test_half_the_steps_on_a_stop_is_parked_less_is_motionless() -> None:
    on, off = still((140.0, 30.0)), still((100.0, 30.0))
    steps, reaches = evaluation([on, off], [False, False])
    assert summarise(steps, reaches, Q_MIN, Q_MAX)["label"] == PARKED
    assert summarise(steps, reaches, Q_MIN, Q_MAX, BehaviourRule(stop_share=0.6))["label"] == MOTIONLESS


def test_saturated_share_counts_commands_beyond_the_paper_cut() -> None:
    # a constant bang-bang command (the actor at the bounds of its output) against a graded one
    for exc, share in ((0.98, 1.0), (0.01, 1.0), (0.5, 0.0), (0.95, 0.0), (0.05, 0.0)):
        steps, reaches = evaluation([still((60.0, 60.0))] * 2, [False, False], exc=exc)
        assert summarise(steps, reaches, Q_MIN, Q_MAX)["saturated_share"] == share, exc
    # brachialis and biceps at 0.98, the other four graded at 0.3: 2 of 6 commands saturated
    steps, reaches = evaluation([still((60.0, 160.0))] * 2, [False, False], exc=0.3)
    steps["exc_brachialis"] = steps["exc_biceps"] = 0.98
    s = summarise(steps, reaches, Q_MIN, Q_MAX)
    assert s["saturated_share"] == pytest.approx(2 / 6) and s["label"] == PARKED
    # the cut is an argument
    assert summarise(steps, reaches, Q_MIN, Q_MAX, BehaviourRule(saturated_low=0.35))["saturated_share"] == 1.0


def test_bad_rules_and_empty_evaluations_are_refused() -> None:
    with pytest.raises(ValueError, match="saturated_low"):
        BehaviourRule(saturated_low=0.9, saturated_high=0.5)
    with pytest.raises(ValueError, match="reaching_min"):
        BehaviourRule(reaching_min=1.5)
    with pytest.raises(ValueError, match="no steps"):
        summarise(pd.DataFrame(), pd.DataFrame(), Q_MIN, Q_MAX)


# --- the behaviour stage and its report section, on crafted evaluation logs ----------------------------------
REPO = Path(__file__).resolve().parents[1]
CRAFTED = {  # run -> (joint path of every reach [deg], successes of 4 reaches, excitation)
    ("td3", True, 1.0, 0): (((30, 30), (70, 80)), [True] * 4, 0.3),
    ("td3", False, 1.0, 0): (((140, 0), (140, 0)), [False] * 4, 0.02),
    ("ddpg", False, 1.0, 0): (((50, 60), (50, 60)), [True, False, False, False], 0.0),
    ("ddpg", True, 1.0, 0): (((30, 30), (100, 120)), [False, True, False, False], 0.5),
}


def write_log(path: Path, q_deg: tuple[tuple[float, float], tuple[float, float]], success: list[bool],
              exc: float) -> None:
    """An evaluation log whose reaches all follow the joint path q_deg[0] -> q_deg[1] in 50 steps."""
    from armrepro.logs.writer import ReachLogWriter

    q = line(*q_deg)
    path.parent.mkdir(parents=True, exist_ok=True)
    with ReachLogWriter(path, transforms=False) as w:
        for r, ok in enumerate(success):
            tq = np.radians([60.0, 60.0])
            for k in range(len(q)):
                w.add_step(reach=r, step=k, t=k * 0.02, q=q[k], dq=np.zeros(2), excitation=np.full(6, exc),
                           activation=np.full(6, exc), hand=endpoint(P, q[k]), target_q=tq,
                           target_xy=endpoint(P, tq), radius=0.075, in_target=ok)
            w.end_reach(reach=r, success=ok, time_to_target=0.0 if ok else None, start_q=q[0], target_q=tq,
                        target_xy=endpoint(P, tq), radius=0.075, n_steps=len(q) - 1)


@pytest.fixture
def crafted_study(tmp_path: Path) -> tuple[Path, Path]:
    from armrepro.algorithms import condition_label
    from armrepro.publish import tables

    study = tmp_path / "study"
    rows = []
    for (algo, her, s, seed), (qd, ok, exc) in CRAFTED.items():
        mcap = f"eval/logs/algo={algo}/her={her}/strength={s}/seed={seed}.mcap"
        write_log(study / mcap, qd, ok, exc)
        rows.append({"algo": algo, "her": her, "strength": s, "seed": seed, "condition": condition_label(algo, her),
                     "n_reaches": len(ok), "fraction_success": float(np.mean(ok)), "mcap": mcap})
    (study / "eval").mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).reindex(columns=tables.EVAL_RUN_COLUMNS).to_csv(study / "eval" / "runs.csv", index=False)
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params.update(profile="smoke", backend="sb3")
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    return study, tmp_path / "params.yaml"


def test_behaviour_stage_labels_every_run_and_counts_them(crafted_study: tuple[Path, Path]) -> None:
    from armrepro.stages import behaviour as stage

    study, params = crafted_study
    stage.main(["--params", str(params), "--study", str(study)])
    runs = pd.read_csv(study / "behaviour" / "runs.csv")
    got = {(r.algo, bool(r.her)): r.label for r in runs.itertuples()}
    assert got == {("td3", True): REACHING, ("td3", False): PARKED, ("ddpg", False): MOTIONLESS,
                   ("ddpg", True): MISSING}
    sat = {(r.algo, bool(r.her)): r.saturated_share for r in runs.itertuples()}
    assert sat == {("td3", True): 0.0, ("td3", False): 1.0, ("ddpg", False): 1.0, ("ddpg", True): 0.0}
    counts = pd.read_csv(study / "behaviour" / "counts.csv")
    assert len(counts) == 4 * 4 and counts.groupby("condition")["n_runs"].sum().eq(1).all()
    meta = json.loads((study / "behaviour" / "meta.json").read_text())
    assert meta["n_runs"] == 4 and meta["reaching_min"] == 0.9 and meta["q_max"][0] == pytest.approx(P.q_max[0])


def test_behaviour_stage_refuses_a_bad_threshold(crafted_study: tuple[Path, Path]) -> None:
    from armrepro.stages import behaviour as stage

    study, params = crafted_study
    with pytest.raises(SystemExit) as e:
        stage.main(["--params", str(params), "--study", str(study), "--stop-share", "2"])
    assert e.value.code == 1 and not (study / "behaviour").exists()


def test_report_section_shows_the_counts_beside_the_paper(crafted_study: tuple[Path, Path]) -> None:
    from armrepro.report.document import _behaviour
    from armrepro.report.inputs import OPTIONAL_TABLES, ReportInputs, read_meta, read_table
    from armrepro.stages import behaviour as stage

    study, params = crafted_study
    stage.main(["--params", str(params), "--study", str(study)])
    frames = {k: read_table(study / p.relative_to("outputs"), c, s) for k, (p, c, s) in OPTIONAL_TABLES.items()
              if k.startswith("behav")}
    empty = pd.DataFrame()
    inp = ReportInputs(outputs=study, eval_runs=empty, eval_curves=empty, shrink_runs=empty, coact_hist=empty,
                       coact_extremes=empty, coact_nactive=empty, **frames,
                       behav_meta=read_meta(study / "behaviour" / "meta.json"))
    text = re.sub(r" +", " ", "\n".join(_behaviour(inp)))  # markdown tables are padded
    assert "| TD3 | 100 % | 1 | 0 | 1 | 0 | 0 |" in text
    # the one run with no success is the parked TD3: 1.00 still, 1.00 on a stop, excitation 0.02
    assert ("| controllers that acquired no target | 1 | 1.00 still (1.00 on a joint stop); median mean excitation 0.02; "
            "median share of saturated commands 1.00 (below 5% or above 95%)") in text
    assert "nearly motionless near the limits of motion" in text
    assert "(140°, 0°): 1" in text
