"""The planar 2-joint, 6-muscle Hill-type arm: pure numerics, no Gymnasium, no learning.

>>> from armrepro.arm import ArmParams, step, endpoint
>>> p = ArmParams(strength=1.0)

``step`` and ``rest_state`` (the numba kernel) load on first use, so importing the parameters
(e.g. from ``armrepro.config``) does not load numba.
"""

from typing import Any

from armrepro.arm.dynamics import (
    coriolis,
    derivatives,
    mass_matrix,
    step_reference,
)
from armrepro.arm.kinematics import arm_points, elbow_position, endpoint, hand_point
from armrepro.arm.muscle import (
    activation_rate,
    force_length,
    force_velocity,
    joint_torques,
    muscle_forces,
    passive_force,
)
from armrepro.arm.params import MUSCLE_CODES, MUSCLE_NAMES, N_MUSCLES, STATE_SIZE, ArmParams

_SIMULATE = ("rest_state", "step")


def __getattr__(name: str) -> Any:
    """Load the numba-backed stepping functions on first access."""
    if name in _SIMULATE:
        from armrepro.arm import simulate

        return getattr(simulate, name)
    raise AttributeError(f"module 'armrepro.arm' has no attribute {name!r}")

__all__ = [
    "ArmParams",
    "MUSCLE_CODES",
    "MUSCLE_NAMES",
    "N_MUSCLES",
    "STATE_SIZE",
    "activation_rate",
    "arm_points",
    "coriolis",
    "derivatives",
    "elbow_position",
    "endpoint",
    "force_length",
    "force_velocity",
    "hand_point",
    "joint_torques",
    "mass_matrix",
    "muscle_forces",
    "passive_force",
    "rest_state",
    "step",
    "step_reference",
]
