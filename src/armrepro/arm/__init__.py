"""The planar 2-joint, 6-muscle Hill-type arm: pure numerics, no Gymnasium, no learning.

>>> from armrepro.arm import ArmParams, step, endpoint
>>> p = ArmParams(strength=1.0)
"""

from armrepro.arm.dynamics import (
    coriolis,
    derivatives,
    kinetic_energy,
    mass_matrix,
    step_reference,
)
from armrepro.arm.kinematics import arm_points, elbow_position, endpoint, hand_point, jacobian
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
    "arm_points",
    "coriolis",
    "derivatives",
    "elbow_position",
    "endpoint",
    "force_length",
    "force_velocity",
    "hand_point",
    "jacobian",
    "joint_torques",
    "kinetic_energy",
    "mass_matrix",
    "muscle_forces",
    "passive_force",
    "rest_state",
    "step",
    "step_reference",
]
