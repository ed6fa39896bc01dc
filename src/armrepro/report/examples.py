"""Fig 5: which controllers and which reaches are shown as "good", "borderline" and "poor" examples.

The rule (also printed in the report):

* candidates are the evaluated runs whose MCAP log exists;
* **good** = the highest final fraction success (ties: lower final median time to target, then the
  tie order); **poor** = the lowest final fraction success among the others (so a run with 0 is
  chosen whenever one exists); **borderline** = the remaining run whose final fraction success is
  closest to 0.5;
* tie order: condition (DDPG, DDPG-HER, TD3, TD3-HER), then strength (100 % before 50 %), then seed;
* the reach drawn: for good and borderline, among the run's successful reaches if it has any; for
  poor, among its failed reaches if it has any (else among all its reaches), the one whose
  start-to-target distance is closest to the paper's mean target separation (27 cm, §II.B);
  ties: lower reach id.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from armrepro.arm import ArmParams, elbow_position, endpoint
from armrepro.report import paper
from armrepro.report.conditions import present

ROLES: tuple[str, ...] = ("good", "borderline", "poor")


def _tie_order(runs: pd.DataFrame) -> pd.DataFrame:
    order = present(runs).order  # the registry's order (for the paper's algorithms, Table I's)
    out = runs.copy()
    out["_cond"] = out["condition"].map(order).fillna(len(order))
    out["_strength"] = -out["strength"].astype(float)
    out["_seed"] = out["seed"].astype(float)
    return out


def pick_examples(runs: pd.DataFrame) -> dict[str, pd.Series | None]:
    """{role: run row or None} for roles good, borderline, poor by the rule of this module."""
    df = _tie_order(runs[np.isfinite(runs["fraction_success"].astype(float))])
    ties = ["_cond", "_strength", "_seed"]
    picked: dict[str, pd.Series | None] = {r: None for r in ROLES}
    if df.empty:
        return picked
    df = df.assign(_fs=df["fraction_success"].astype(float),
                   _ttt=df["ttt_median"].astype(float).fillna(math.inf))
    good = df.sort_values(["_fs", "_ttt", *ties], ascending=[False, True, True, True, True],
                          kind="mergesort").index[0]
    picked["good"] = runs.loc[good]
    rest = df.drop(index=good)
    if not rest.empty:
        poor = rest.sort_values(["_fs", *ties], kind="mergesort").index[0]
        picked["poor"] = runs.loc[poor]
        rest = rest.drop(index=poor)
    if not rest.empty:
        rest = rest.assign(_dist=(rest["_fs"] - 0.5).abs())
        picked["borderline"] = runs.loc[rest.sort_values(["_dist", *ties], kind="mergesort").index[0]]
    return picked


#: whether the reach drawn for a role should be a successful one (else a failed one), when available
PREFER_SUCCESS: dict[str, bool] = {"good": True, "borderline": True, "poor": False}


def choose_reach(reaches: pd.DataFrame, arm: ArmParams | None = None,
                 prefer_success: bool = True) -> int | None:
    """Reach id to draw: successful (or failed) if any, start-to-target distance nearest 27 cm [m]; None if
    there are no reaches."""
    if reaches.empty:
        return None
    arm = arm or ArmParams()
    start = endpoint(arm, reaches[["start_q1", "start_q2"]].to_numpy(dtype=float))
    target = reaches[["target_x", "target_y"]].to_numpy(dtype=float)
    dist = np.linalg.norm(start - target, axis=1)
    df = reaches.assign(_d=np.abs(dist - paper.TARGET_SEPARATION_M.number))
    df["_d"] = df["_d"].fillna(math.inf)
    ok = df[df["success"].astype(bool) == prefer_success]
    pool = ok if not ok.empty else df
    return int(pool.sort_values(["_d", "reach"], kind="mergesort")["reach"].iloc[0])


def arm_points(steps: pd.DataFrame, arm: ArmParams | None = None,
               upper_arm_length: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(elbow, hand) positions [m], each (n_steps, 2), of one reach's steps (shoulder at the origin).

    The elbow comes from the joint angles; ``upper_arm_length`` (e.g. from the log's metadata)
    overrides the arm's default. The hand is the logged endpoint, or computed when not logged.
    """
    arm = arm or ArmParams()
    q = steps[["q1", "q2"]].to_numpy(dtype=float)
    elbow = elbow_position(arm, q)
    if upper_arm_length is not None and math.isfinite(upper_arm_length) and upper_arm_length > 0:
        elbow = elbow * (upper_arm_length / arm.upper_arm_length)
    hand = steps[["hand_x", "hand_y"]].to_numpy(dtype=float)
    bad = ~np.isfinite(hand).all(axis=1)
    if bad.any():
        hand[bad] = endpoint(arm, q[bad])
    return elbow, hand
