"""What a controller does in an evaluation: the four behaviours of the paper's section IV.A.

The paper (section IV.A, Fig 5) sorts its final controllers by what they do: good ones accelerate
the hand to the target and decelerate in it; borderline ones move indirectly and acquire some
targets; failed ones "tended to remain nearly motionless near the limits of motion" with outputs
"close to 0". :func:`summarise` gives each controller one of four labels from its evaluation's steps:

* ``reaching``: it acquires at least ``reaching_min`` of its targets;
* ``parked on a joint stop``: otherwise, the hand hardly moves (median path per reach below
  ``still_path``) and a joint is on its limit for at least ``stop_share`` of the steps;
* ``motionless in the workspace``: the hand hardly moves, mostly off the stops;
* ``moving but missing``: the hand moves but acquires fewer targets (the paper's borderline
  controllers are here, with success > 0).

Beside the label, the share of *saturated* commands (below ``saturated_low`` or above
``saturated_high``, the paper's own 5 % / 95 % cut of §III.D) tells a controller whose actor has run
into the bounds of its output (a constant bang-bang command) from one that grades its commands.

The thresholds are definitions of this analysis, not fitted to anything; they are arguments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import pandas as pd

from armrepro.arm.params import MUSCLE_NAMES

REACHING = "reaching"
PARKED = "parked on a joint stop"
MOTIONLESS = "motionless in the workspace"
MISSING = "moving but missing"
LABELS: tuple[str, ...] = (REACHING, PARKED, MOTIONLESS, MISSING)


@dataclass(frozen=True)
class BehaviourRule:
    """Thresholds of the classification (SI units)."""

    reaching_min: float = 0.9  # fraction of reaches acquired ("nearly 100 %"; the coactivation cut)
    still_path: float = 0.02  # m: median hand path per reach below this is "motionless"
    stop_share: float = 0.5  # share of steps with a joint on its limit that counts as "parked"
    stop_tol: float = 1e-6  # rad: a joint this close to a limit is on it
    saturated_low: float = 0.05  # a command below this is saturated low (paper §III.D: "below 5 %")
    saturated_high: float = 0.95  # a command above this is saturated high ("above 95 %")

    def __post_init__(self) -> None:
        if not 0.0 <= self.saturated_low < self.saturated_high <= 1.0:
            raise ValueError("need 0 <= saturated_low < saturated_high <= 1, got "
                             f"{self.saturated_low!r}, {self.saturated_high!r}")
        for name in ("reaching_min", "stop_share"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be a fraction in [0, 1], got {v!r}")
        if not self.still_path >= 0.0 or not self.stop_tol >= 0.0:
            raise ValueError("still_path [m] and stop_tol [rad] must be non-negative")


def on_stop(q: np.ndarray, q_min: Sequence[float], q_max: Sequence[float], tol: float = 1e-6) -> np.ndarray:
    """Whether any joint of postures q (..., 2) [rad] is within ``tol`` of its limit -> (...,) bool."""
    q = np.asarray(q, dtype=np.float64)
    return np.any((q <= np.asarray(q_min) + tol) | (q >= np.asarray(q_max) - tol), axis=-1)


def hand_paths(steps: pd.DataFrame) -> pd.Series:
    """Hand path length [m] of each reach (index: reach) from the per-step hand positions."""
    s = steps.sort_values(["reach", "step"])
    dx = s.groupby("reach")["hand_x"].diff()
    dy = s.groupby("reach")["hand_y"].diff()
    return np.hypot(dx, dy).fillna(0.0).groupby(s["reach"]).sum()


def summarise(steps: pd.DataFrame, reaches: pd.DataFrame, q_min: Sequence[float], q_max: Sequence[float],
              rule: BehaviourRule = BehaviourRule()) -> dict[str, Any]:
    """The behaviour of one controller over an evaluation: its measures and its label.

    ``steps`` and ``reaches`` are a reach log's tables (:class:`armrepro.logs.ReachLog`); ``q_min``,
    ``q_max`` the arm's joint limits [rad]. Returns success, median hand path per reach [m], share of
    steps on a joint stop, mean excitation, share of saturated commands, median final posture [deg] and
    ``label``.
    """
    if steps.empty or reaches.empty:
        raise ValueError("an evaluation with no steps or no reaches cannot be classified")
    q = steps[["q1", "q2"]].to_numpy()
    stop = on_stop(q, q_min, q_max, rule.stop_tol)
    exc = steps[[f"exc_{m}" for m in MUSCLE_NAMES]].to_numpy()
    ordered = steps.sort_values(["reach", "step"])
    last = ordered.groupby("reach").tail(1)
    success = float(reaches["success"].astype(bool).mean())
    path = float(hand_paths(ordered).median())
    stop_share = float(stop.mean())
    if success >= rule.reaching_min:
        label = REACHING
    elif path < rule.still_path:
        label = PARKED if stop_share >= rule.stop_share else MOTIONLESS
    else:
        label = MISSING
    return {
        "label": label,
        "success": success,
        "path_per_reach": path,
        "stop_share": stop_share,
        "mean_excitation": float(exc.mean()),
        "saturated_share": float(((exc < rule.saturated_low) | (exc > rule.saturated_high)).mean()),
        "final_q1_deg": float(np.degrees(last["q1"].median())),
        "final_q2_deg": float(np.degrees(last["q2"].median())),
    }
