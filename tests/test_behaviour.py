"""The failure-mode classifier (armrepro.behaviour) on crafted evaluation trajectories."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from armrepro.arm import ArmParams, endpoint
from armrepro.arm.params import MUSCLE_NAMES
from armrepro.behaviour import (MISSING, MOTIONLESS, PARKED, REACHING, BehaviourRule, hand_paths, on_stop,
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


def test_bad_rules_and_empty_evaluations_are_refused() -> None:
    with pytest.raises(ValueError, match="reaching_min"):
        BehaviourRule(reaching_min=1.5)
    with pytest.raises(ValueError, match="no steps"):
        summarise(pd.DataFrame(), pd.DataFrame(), Q_MIN, Q_MAX)
