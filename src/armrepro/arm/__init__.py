"""The planar 2-joint, 6-muscle Hill-type arm: pure numerics, no Gymnasium, no learning.

>>> from armrepro.arm import ArmParams, step, endpoint
>>> p = ArmParams(strength=1.0)
"""

from armrepro.arm.dynamics import (
    coriolis,
    derivatives,
    mass_matrix,
    step_reference,
)
from armrepro.arm.kinematics import elbow_position, endpoint
from armrepro.arm.muscle import (
    activation_rate,
    force_length,
    force_velocity,
    joint_torques,
    muscle_forces,
    passive_force,
)
from armrepro.arm.params import MUSCLE_CODES, MUSCLE_NAMES, N_MUSCLES, STATE_SIZE, ArmParams
from armrepro.arm.simulate import rest_state, step

__all__ = [
    "ArmParams",
    "MUSCLE_CODES",
    "MUSCLE_NAMES",
    "N_MUSCLES",
    "STATE_SIZE",
    "activation_rate",
    "coriolis",
    "derivatives",
    "elbow_position",
    "endpoint",
    "force_length",
    "force_velocity",
    "joint_torques",
    "mass_matrix",
    "muscle_forces",
    "passive_force",
    "rest_state",
    "step",
    "step_reference",
]
