"""A fixed (untrained) joint-space reach controller: proportional-derivative drive split onto the six muscles.

For each joint the drive is ``kp * (q_target - q) - kd * dq`` (positive: flexion); a flexor gets
``baseline + drive`` and its antagonist ``baseline - drive`` (clipped to [0, 1]), the biarticular
pair (biceps / triceps long head) the mean drive of both joints. The baseline co-contraction adds
stiffness. With the defaults it acquires every target of the paper's task (7.5 cm, 1 s), which makes
it a reference for what a trained controller should reach, not a model of one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armrepro.task import ArmReachEnv

#: Sign of each muscle's action per joint (flexion +), in MUSCLE_NAMES order: AD, PD, BRA, TRIsh, BIC, TRIl.
SHOULDER_SIGN = np.array([1.0, -1.0, 0.0, 0.0, 0.5, -0.5])
ELBOW_SIGN = np.array([0.0, 0.0, 1.0, -1.0, 0.5, -0.5])


@dataclass
class JointSpaceController:
    """``policy(obs)`` for ``run_reaches``: reads the joint state and target of ``env`` (gains per rad, per rad/s)."""

    env: ArmReachEnv
    kp: float = 2.0  # excitation per rad of joint-angle error
    kd: float = 0.2  # excitation per rad/s of joint velocity
    baseline: float = 0.1  # co-contraction of every muscle

    def excitation(self, q: np.ndarray, dq: np.ndarray, q_target: np.ndarray) -> np.ndarray:
        """Excitations (6,) in [0, 1] for joint angles ``q`` [rad], velocities ``dq`` [rad/s] and target ``q_target`` [rad]."""
        drive = self.kp * (np.asarray(q_target, float) - q) - self.kd * np.asarray(dq, float)
        return np.clip(self.baseline + drive[0] * SHOULDER_SIGN + drive[1] * ELBOW_SIGN, 0.0, 1.0)

    def __call__(self, obs: object) -> np.ndarray:
        """Excitations for the env's current state and target (``obs`` is not needed)."""
        x = self.env.state
        return self.excitation(x[:2], x[2:4], self.env.goal)


__all__ = ["ELBOW_SIGN", "SHOULDER_SIGN", "JointSpaceController"]
