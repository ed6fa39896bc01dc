"""Hill-type muscle model (rigid tendon, constant moment arms), vectorised numpy reference.

Formulas of ``docs/model.md``, section Muscles (van den Bogert's model, OpenSim ``VandenBogert2011Muscle``).
These are the readable reference; :mod:`armrepro.arm.kernel` holds the compiled scalar twin that
the simulator runs, and the tests keep the two equal.
"""

from __future__ import annotations

import numpy as np

from armrepro.arm.params import ArmParams


def activation_rate(u: np.ndarray, a: np.ndarray, t_act: float, t_deact: float) -> np.ndarray:
    """da/dt = (u - a) (u / T_act + (1 - u) / T_deact) [1/s]."""
    return (u - a) * (u / t_act + (1.0 - u) / t_deact)


def force_length(l_norm: np.ndarray, width: float = 0.63) -> np.ndarray:
    """Active force-length factor f_L = exp(-((l~ - 1) / W)^2) (dimensionless)."""
    return np.exp(-(((l_norm - 1.0) / width) ** 2))


def force_velocity(
    v: np.ndarray, v_max: np.ndarray | float, a_hill: float = 0.25, g_max: float = 1.4
) -> np.ndarray:
    """Force-velocity factor f_V(v), v in m/s (+ = lengthening); Hill below 0, Katz above, >= 0."""
    v = np.asarray(v, dtype=np.float64)
    v_max = np.asarray(v_max, dtype=np.float64)
    c = v_max * a_hill * (g_max - 1.0) / (a_hill + 1.0)
    # Both branches are evaluated everywhere; each is only kept where it applies, so a pole of
    # the unused branch (v = -c or v = A V_max) must not warn.
    with np.errstate(divide="ignore", invalid="ignore"):
        concentric = (v_max + v) / (v_max - v / a_hill)
        eccentric = (g_max * v + c) / (v + c)
    f = np.where(v < 0.0, concentric, eccentric)
    return np.maximum(f, 0.0)


def passive_force(
    l_norm: np.ndarray, slack: float = 1.5, stiffness: float = 16.0, cap: float = 1.0
) -> np.ndarray:
    """Parallel elastic force in units of F_max: min(k (l~ - slack)_+^2, cap)."""
    stretch = np.maximum(l_norm - slack, 0.0)
    return np.minimum(stiffness * stretch**2, cap)


def fibre_length(p: ArmParams, q: np.ndarray) -> np.ndarray:
    """Fibre lengths l_i = L_opt,i - sum_j R_ij (q_j - q*_j), q (..., 2) -> (..., 6) [m]."""
    dq = np.asarray(q, dtype=np.float64) - np.asarray(p.q_opt)
    return p.l_opt_array - dq @ p.moment_arm_matrix.T


def fibre_velocity(p: ArmParams, dq: np.ndarray) -> np.ndarray:
    """Fibre velocities v_i = -sum_j R_ij dq_j, (..., 2) -> (..., 6) [m/s, + = lengthening]."""
    return -np.asarray(dq, dtype=np.float64) @ p.moment_arm_matrix.T


def muscle_forces(p: ArmParams, q: np.ndarray, dq: np.ndarray, a: np.ndarray) -> np.ndarray:
    """F_i = s F_max,i (a_i f_L f_V + f_P), shapes (..., 2), (..., 2), (..., 6) -> (..., 6) [N]."""
    l_norm = fibre_length(p, q) / p.l_opt_array
    v = fibre_velocity(p, dq)
    active = (
        np.asarray(a, dtype=np.float64)
        * force_length(l_norm, p.fl_width)
        * force_velocity(v, p.v_max, p.fv_a_hill, p.fv_g_max)
    )
    passive = passive_force(l_norm, p.pee_slack, p.pee_stiffness, p.pee_cap)
    return p.f_max_scaled * (active + passive)


def joint_torques(p: ArmParams, q: np.ndarray, dq: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Muscle joint torques tau = R^T F, shape (..., 2) [N m]."""
    return muscle_forces(p, q, dq, a) @ p.moment_arm_matrix
