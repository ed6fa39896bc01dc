"""Forward kinematics of the planar arm: hand endpoint and elbow (metres, radians)."""

from __future__ import annotations

import math

import numpy as np

from armrepro.arm.params import ArmParams


def endpoint(p: ArmParams, q: np.ndarray) -> np.ndarray:
    """Hand position [m] from joint angles q (..., 2) [rad] -> (..., 2); shoulder at the origin."""
    q = np.asarray(q, dtype=np.float64)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    l1, l2 = p.upper_arm_length, p.endpoint_from_elbow
    return np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)], axis=-1)


def elbow_position(p: ArmParams, q: np.ndarray) -> np.ndarray:
    """Elbow position [m] from joint angles q (..., 2) [rad] -> (..., 2)."""
    q1 = np.asarray(q, dtype=np.float64)[..., 0]
    return p.upper_arm_length * np.stack([np.cos(q1), np.sin(q1)], axis=-1)



def arm_points(l1: float, l2: float, q1: float, q2: float) -> tuple[float, float, float, float]:
    """Elbow and hand (ex, ey, hx, hy) [m] of one posture q1, q2 [rad], segment lengths l1, l2 [m]."""
    ex, ey = l1 * math.cos(q1), l1 * math.sin(q1)
    q12 = q1 + q2
    return ex, ey, ex + l2 * math.cos(q12), ey + l2 * math.sin(q12)


def hand_point(l1: float, l2: float, q1: float, q2: float) -> tuple[float, float]:
    """Hand (x, y) [m] of one posture q1, q2 [rad], segment lengths l1, l2 [m]; shoulder at the origin."""
    _, _, hx, hy = arm_points(l1, l2, q1, q2)
    return hx, hy
