"""Rigid-body dynamics and the plain-numpy reference integrator of the arm.

Equations of ``docs/model.md`` (skeleton dynamics, joint limits, integration): M(q) ddq + c(q, dq) = R^T F, forward Euler
with ``n_sub`` sub-steps per 20 ms control step, activations clipped to [0, 1] and inelastic joint
stops after every sub-step. :func:`step_reference` is the vectorised numpy form used as the
correctness and speed baseline; :func:`armrepro.arm.step` runs the compiled kernel.
"""

from __future__ import annotations

import numpy as np

from armrepro.arm.muscle import activation_rate, joint_torques
from armrepro.arm.params import N_MUSCLES, STATE_SIZE, ArmParams


def mass_matrix(p: ArmParams, q2: np.ndarray | float) -> np.ndarray:
    """Joint-space inertia M(q2), shape (..., 2, 2) [kg m^2]."""
    a, b, d = p.mass_coeffs
    c2 = np.cos(np.asarray(q2, dtype=np.float64))
    m11, m12 = a + 2.0 * b * c2, d + b * c2
    m22 = np.full_like(c2, d)
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def coriolis(p: ArmParams, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Velocity-product torques c(q, dq), shape (..., 2) [N m]; M ddq + c = tau."""
    _, b, _ = p.mass_coeffs
    q, dq = np.asarray(q, dtype=np.float64), np.asarray(dq, dtype=np.float64)
    h = b * np.sin(q[..., 1])
    dq1, dq2 = dq[..., 0], dq[..., 1]
    return np.stack([-h * (2.0 * dq1 * dq2 + dq2**2), h * dq1**2], axis=-1)


def derivatives(p: ArmParams, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """State derivative dx/dt for x (..., 10) and excitations u (..., 6) in [0, 1]."""
    x = np.asarray(x, dtype=np.float64)
    q, dq, a = x[..., 0:2], x[..., 2:4], x[..., 4:]
    tau = joint_torques(p, q, dq, a) - coriolis(p, q, dq) - p.joint_damping * dq
    m = mass_matrix(p, q[..., 1])
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] ** 2
    ddq1 = (m[..., 1, 1] * tau[..., 0] - m[..., 0, 1] * tau[..., 1]) / det
    ddq2 = (m[..., 0, 0] * tau[..., 1] - m[..., 0, 1] * tau[..., 0]) / det
    da = activation_rate(np.asarray(u, dtype=np.float64), a, p.t_act, p.t_deact)
    return np.concatenate([dq, ddq1[..., None], ddq2[..., None], da], axis=-1)


def apply_joint_stops(p: ArmParams, x: np.ndarray) -> np.ndarray:
    """Inelastic stops in place: clamp q to [q_min, q_max], drop the outward velocity (x (..., 10))."""
    for j in range(2):
        low = x[..., j] <= p.q_min[j]
        x[..., j] = np.where(low, p.q_min[j], x[..., j])
        x[..., 2 + j] = np.where(low, np.maximum(x[..., 2 + j], 0.0), x[..., 2 + j])
        high = x[..., j] >= p.q_max[j]
        x[..., j] = np.where(high, p.q_max[j], x[..., j])
        x[..., 2 + j] = np.where(high, np.minimum(x[..., 2 + j], 0.0), x[..., 2 + j])
    return x


def step_reference(p: ArmParams, x: np.ndarray, u: np.ndarray, n_sub: int = 20) -> np.ndarray:
    """One control step (p.dt seconds) by forward Euler with n_sub sub-steps, plain numpy."""
    x = np.array(x, dtype=np.float64)  # copy: the caller's state is never modified
    if x.shape[-1] != STATE_SIZE or np.shape(u)[-1] != N_MUSCLES:
        raise ValueError(f"x must be (..., {STATE_SIZE}) and u (..., {N_MUSCLES})")
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    h = p.dt / n_sub
    for _ in range(n_sub):
        x = x + h * derivatives(p, x, u)
        x[..., 4:] = np.clip(x[..., 4:], 0.0, 1.0)
        apply_joint_stops(p, x)
    return x
