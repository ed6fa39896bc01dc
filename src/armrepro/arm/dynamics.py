"""Rigid-body dynamics and the plain-numpy reference integrator of the arm.

Equations of ``docs/model.md`` (skeleton dynamics, joint limits, integration): M(q) ddq + c(q, dq) = R^T F, forward Euler
with ``n_sub`` sub-steps per 20 ms control step, activations clipped to [0, 1], and joint stops
(``ArmParams.joint_stops``): rigid unilateral constraints with an inelastic impact after every
sub-step (the default), MotorNet's clamp, or MuJoCo-style soft limits. :func:`step_reference` is the vectorised numpy form used as the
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


def impedance(p: ArmParams, dist: np.ndarray) -> np.ndarray:
    """MuJoCo's solimp impedance d [-] of the soft limits at a violation ``dist`` >= 0 [rad]."""
    dmin, dmax, width, mid, power = p.limit_solimp
    x = np.minimum(np.asarray(dist, dtype=np.float64) / width, 1.0)
    y = np.where(x <= mid, x**power / mid ** (power - 1.0), 1.0 - (1.0 - x) ** power / (1.0 - mid) ** (power - 1.0))
    return dmin + y * (dmax - dmin)


def limit_lcp(on1: np.ndarray, on2: np.ndarray, g11: np.ndarray, g12: np.ndarray, g22: np.ndarray,
              e1: np.ndarray, e2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forces (f1, f2) of the 2-constraint LCP f >= 0, w = G f - e >= 0, f w = 0 (G symmetric positive definite).

    Only constraints with ``on`` set take part; the active set is found by enumeration (both, one, none).
    """
    e1, e2 = np.where(on1, e1, 0.0), np.where(on2, e2, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dg = g11 * g22 - g12 * g12
        b1, b2 = (g22 * e1 - g12 * e2) / dg, (g11 * e2 - g12 * e1) / dg
        both = on1 & on2 & (b1 >= 0) & (b2 >= 0)
        a1 = ~both & on1 & (e1 > 0) & (~on2 | (g12 * (e1 / g11) - e2 >= 0))
        a2 = ~both & ~a1 & on2 & (e2 > 0) & (~on1 | (g12 * (e2 / g22) - e1 >= 0))
        f1 = np.where(both, b1, np.where(a1, e1 / g11, 0.0))
        f2 = np.where(both, b2, np.where(a2, e2 / g22, 0.0))
    return f1, f2


def soft_limit_torques(p: ArmParams, q: np.ndarray, dq: np.ndarray, ddq0: np.ndarray, m: np.ndarray,
                       h: float = 0.0) -> np.ndarray:
    """Joint torques [N m] (..., 2) of MuJoCo-style soft joint limits, given the free accelerations ddq0.

    Per violated limit: constraint coordinate s q (s = +1 at the lower stop, -1 at the upper),
    violation r < 0, reference acceleration a_ref = -b v - k r (b = 2 / (d_max tc), k = d / (d_max^2
    tc^2 zeta^2), tc at least 2 h); forces f >= 0 solve the LCP (A + R) f - (a_ref - a0) >= 0 with
    A = J M^-1 J^T and R = diag((1 - d) / d A_jj). ``m``: mass matrices (..., 2, 2); ``h``: Euler step [s].
    """
    q, dq, ddq0 = (np.asarray(v, dtype=np.float64) for v in (q, dq, ddq0))
    lo, hi = np.asarray(p.q_min), np.asarray(p.q_max)
    s = np.where(q < lo, 1.0, np.where(q > hi, -1.0, 0.0))
    r = np.where(s > 0, q - lo, np.where(s < 0, hi - q, 0.0))
    on = s != 0.0
    d = np.where(on, impedance(p, -r), 1.0)
    tc = max(p.limit_timeconst, 2.0 * h)
    dmax, zeta = p.limit_solimp[1], p.limit_dampratio
    a_ref = -2.0 / (dmax * tc) * (s * dq) - d / (dmax**2 * tc**2 * zeta**2) * r
    e = np.where(on, a_ref - s * ddq0, 0.0)
    minv = np.linalg.inv(m)
    g11, g22 = minv[..., 0, 0] / d[..., 0], minv[..., 1, 1] / d[..., 1]
    g12 = s[..., 0] * s[..., 1] * minv[..., 0, 1]
    f1, f2 = limit_lcp(on[..., 0], on[..., 1], g11, g12, g22, e[..., 0], e[..., 1])
    return np.stack([s[..., 0] * f1, s[..., 1] * f2], axis=-1)


def _stop_signs(p: ArmParams, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Per joint +1 on (or past) its lower stop, -1 on its upper one, 0 inside or leaving (..., 2)."""
    lo, hi = np.asarray(p.q_min), np.asarray(p.q_max)
    return np.where((q <= lo) & (dq <= 0.0), 1.0, np.where((q >= hi) & (dq >= 0.0), -1.0, 0.0))


def rigid_stop_torques(p: ArmParams, q: np.ndarray, dq: np.ndarray, ddq0: np.ndarray,
                       m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constraint torques [N m] (..., 2) of rigid joint stops, and which joints they hold (..., 2) bool.

    A joint on its stop and not leaving it is a unilateral constraint s q >= s q_stop: the forces
    lambda >= 0 make the constrained accelerations s ddq = s ddq0 + (S M^-1 S lambda) >= 0, zero
    where lambda > 0 (the LCP with G = S M^-1 S and e = -s ddq0); ``ddq0``: the free accelerations.
    """
    q, dq, ddq0 = (np.asarray(v, dtype=np.float64) for v in (q, dq, ddq0))
    s = _stop_signs(p, q, dq)
    minv = np.linalg.inv(m)
    f1, f2 = limit_lcp(s[..., 0] != 0, s[..., 1] != 0, minv[..., 0, 0], s[..., 0] * s[..., 1] * minv[..., 0, 1],
                       minv[..., 1, 1], -s[..., 0] * ddq0[..., 0], -s[..., 1] * ddq0[..., 1])
    return np.stack([s[..., 0] * f1, s[..., 1] * f2], axis=-1), np.stack([f1 > 0, f2 > 0], axis=-1)


def apply_rigid_stops(p: ArmParams, x: np.ndarray) -> np.ndarray:
    """Rigid stops after a sub-step, in place: clamp q to [q_min, q_max], then an inelastic impact (x (..., 10)).

    The impulses P >= 0 at the joints on a stop remove their outward velocity through the mass
    matrix: dq' = dq + M^-1 S P with s dq' >= 0, zero where P > 0 (the LCP with e = -s dq), so the
    other joint keeps the momentum of its own equation of motion.
    """
    lo, hi = np.asarray(p.q_min), np.asarray(p.q_max)
    x[..., 0:2] = np.clip(x[..., 0:2], lo, hi)
    q, dq = x[..., 0:2], x[..., 2:4]
    s = _stop_signs(p, q, dq)
    minv = np.linalg.inv(mass_matrix(p, q[..., 1]))
    f1, f2 = limit_lcp(s[..., 0] != 0, s[..., 1] != 0, minv[..., 0, 0], s[..., 0] * s[..., 1] * minv[..., 0, 1],
                       minv[..., 1, 1], -s[..., 0] * dq[..., 0], -s[..., 1] * dq[..., 1])
    imp = np.stack([s[..., 0] * f1, s[..., 1] * f2], axis=-1)
    new = dq + np.einsum("...ij,...j->...i", minv, imp)
    new = np.where(np.stack([f1 > 0, f2 > 0], axis=-1), 0.0, new)  # a stopped joint is exactly at rest
    x[..., 2:4] = new
    return x


def derivatives(p: ArmParams, x: np.ndarray, u: np.ndarray, h: float = 0.0) -> np.ndarray:
    """State derivative dx/dt for x (..., 10) and excitations u (..., 6) in [0, 1].

    The joint stops' constraint torques are included: rigid stops hold a joint on its stop (its
    acceleration exactly 0); soft limits push past it, and ``h`` [s] is the integration step their
    time constant must not undercut (MuJoCo's refsafe); the clamp acts only after a step.
    """
    x = np.asarray(x, dtype=np.float64)
    q, dq, a = x[..., 0:2], x[..., 2:4], x[..., 4:]
    tau = joint_torques(p, q, dq, a) - coriolis(p, q, dq) - p.joint_damping * dq
    m = mass_matrix(p, q[..., 1])
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] ** 2
    ddq1 = (m[..., 1, 1] * tau[..., 0] - m[..., 0, 1] * tau[..., 1]) / det
    ddq2 = (m[..., 0, 0] * tau[..., 1] - m[..., 0, 1] * tau[..., 0]) / det
    if p.joint_stops == "soft":
        t_lim = soft_limit_torques(p, q, dq, np.stack([ddq1, ddq2], axis=-1), m, h)
        ddq1 = ddq1 + (m[..., 1, 1] * t_lim[..., 0] - m[..., 0, 1] * t_lim[..., 1]) / det
        ddq2 = ddq2 + (m[..., 0, 0] * t_lim[..., 1] - m[..., 0, 1] * t_lim[..., 0]) / det
    elif p.joint_stops == "rigid":
        t_lim, held = rigid_stop_torques(p, q, dq, np.stack([ddq1, ddq2], axis=-1), m)
        ddq1 = np.where(held[..., 0], 0.0, ddq1 + (m[..., 1, 1] * t_lim[..., 0] - m[..., 0, 1] * t_lim[..., 1]) / det)
        ddq2 = np.where(held[..., 1], 0.0, ddq2 + (m[..., 0, 0] * t_lim[..., 1] - m[..., 0, 1] * t_lim[..., 0]) / det)
    da = activation_rate(np.asarray(u, dtype=np.float64), a, p.t_act, p.t_deact)
    return np.concatenate([dq, ddq1[..., None], ddq2[..., None], da], axis=-1)


def apply_joint_stops(p: ArmParams, x: np.ndarray) -> np.ndarray:
    """MotorNet's clamp in place: clamp q to [q_min, q_max], drop the outward velocity (x (..., 10)).

    The other joint's velocity and acceleration are left as they are: those of the free arm (reading clamp-stops).
    """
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
        x = x + h * derivatives(p, x, u, h)
        x[..., 4:] = np.clip(x[..., 4:], 0.0, 1.0)
        if p.joint_stops == "rigid":
            apply_rigid_stops(p, x)
        elif p.joint_stops == "clamp":
            apply_joint_stops(p, x)
    return x
