"""Compiled (numba) form of the arm's control step: the same equations as
:mod:`armrepro.arm.dynamics`, written per arm on scalars so that 20 sub-steps cost a few
microseconds. ``step_batch`` runs N arms serially; ``step_batch_parallel`` spreads them over
numba's threads. Parameters arrive as the flat arrays of :attr:`ArmParams.packed`, laid out by
the names in :data:`SCALARS` and :data:`MUSCLE_COLUMNS` (the index constants below are derived
from them by name, so packing and kernel cannot disagree about a position). The layout lives in
this file on purpose: numba's cache is keyed on this file, and a layout change must recompile.
"""

from __future__ import annotations

import math

import numba as nb

_JIT = dict(cache=True, nogil=True, error_model="numpy")

#: Order of the scalar parameter vector ``sc`` (names of :meth:`ArmParams.kernel_scalars`).
SCALARS: tuple[str, ...] = (
    "mass_a", "mass_b", "mass_d", "t_act", "t_deact", "fl_width", "fv_a_hill", "fv_g_max",
    "pee_slack", "pee_stiffness", "pee_cap", "q_opt1", "q_opt2", "q_min1", "q_min2", "q_max1", "q_max2",
    "joint_damping", "stop_model", "limit_timeconst", "limit_dampratio", "limit_dmin", "limit_dmax", "limit_width",
    "limit_mid", "limit_power",
)
#: Columns of the per-muscle table ``mus`` (names of :meth:`ArmParams.kernel_muscle_columns`).
MUSCLE_COLUMNS: tuple[str, ...] = ("f_max", "l_opt", "v_max", "r_shoulder", "r_elbow")

# Index constants (numba folds module-level integers into the compiled code).
S_MASS_A = SCALARS.index("mass_a")  # kg m^2, M11 = a + 2 b cos q2
S_MASS_B = SCALARS.index("mass_b")  # kg m^2
S_MASS_D = SCALARS.index("mass_d")  # kg m^2, M22
S_T_ACT = SCALARS.index("t_act")  # s
S_T_DEACT = SCALARS.index("t_deact")  # s
S_FL_WIDTH = SCALARS.index("fl_width")
S_FV_A_HILL = SCALARS.index("fv_a_hill")
S_FV_G_MAX = SCALARS.index("fv_g_max")
S_PEE_SLACK = SCALARS.index("pee_slack")
S_PEE_STIFFNESS = SCALARS.index("pee_stiffness")
S_PEE_CAP = SCALARS.index("pee_cap")
S_Q_OPT1 = SCALARS.index("q_opt1")  # rad
S_Q_OPT2 = SCALARS.index("q_opt2")  # rad
S_Q_MIN1 = SCALARS.index("q_min1")  # rad
S_Q_MIN2 = SCALARS.index("q_min2")  # rad
S_Q_MAX1 = SCALARS.index("q_max1")  # rad
S_Q_MAX2 = SCALARS.index("q_max2")  # rad
S_JOINT_DAMPING = SCALARS.index("joint_damping")  # N m s/rad
S_STOP_MODEL = SCALARS.index("stop_model")  # index in armrepro.arm.params.JOINT_STOPS: 0 rigid, 1 clamp, 2 soft
S_LIMIT_TIMECONST = SCALARS.index("limit_timeconst")  # s, soft limits only
S_LIMIT_DAMPRATIO = SCALARS.index("limit_dampratio")
S_LIMIT_DMIN = SCALARS.index("limit_dmin")
S_LIMIT_DMAX = SCALARS.index("limit_dmax")
S_LIMIT_WIDTH = SCALARS.index("limit_width")  # rad
S_LIMIT_MID = SCALARS.index("limit_mid")
S_LIMIT_POWER = SCALARS.index("limit_power")
M_F_MAX = MUSCLE_COLUMNS.index("f_max")  # N, strength included
M_L_OPT = MUSCLE_COLUMNS.index("l_opt")  # m
M_V_MAX = MUSCLE_COLUMNS.index("v_max")  # m/s
M_R_SHOULDER = MUSCLE_COLUMNS.index("r_shoulder")  # m
M_R_ELBOW = MUSCLE_COLUMNS.index("r_elbow")  # m


@nb.njit(**_JIT)
def _impedance(dist, dmin, dmax, width, mid, power):  # pragma: no cover - compiled
    """MuJoCo's solimp impedance d at a violation ``dist`` >= 0 (polynomial sigmoid from dmin to dmax)."""
    x = dist / width
    if x >= 1.0:
        return dmax
    if x <= mid:
        y = x ** power / mid ** (power - 1.0)
    else:
        y = 1.0 - (1.0 - x) ** power / (1.0 - mid) ** (power - 1.0)
    return dmin + y * (dmax - dmin)


@nb.njit(**_JIT)
def _limit_row(q, dq, ddq0, q_min, q_max, tc, zeta, dmin, dmax, width, mid, power):  # pragma: no cover
    """One joint's soft limit: (sign s, impedance d, reference minus free acceleration) or s = 0 if inside.

    The constraint coordinate is s * q (s = +1 at the lower stop, -1 at the upper), its violation
    r < 0; MuJoCo's reference acceleration is a_ref = -b v - k r with b = 2 / (dmax tc) and
    k = d / (dmax^2 tc^2 zeta^2).
    """
    if q < q_min:
        s, r = 1.0, q - q_min
    elif q > q_max:
        s, r = -1.0, q_max - q
    else:
        return 0.0, 1.0, 0.0
    d = _impedance(-r, dmin, dmax, width, mid, power)
    b = 2.0 / (dmax * tc)
    k = d / (dmax * dmax * tc * tc * zeta * zeta)
    a_ref = -b * (s * dq) - k * r
    return s, d, a_ref - s * ddq0


@nb.njit(**_JIT)
def _limit_forces(on1, on2, g11, g12, g22, e1, e2):  # pragma: no cover - compiled
    """The LCP of two limits: f >= 0, w = G f - e >= 0, f w = 0 (G = A + R, positive definite); (f1, f2)."""
    if on1 and on2:
        dg = g11 * g22 - g12 * g12
        f1 = (g22 * e1 - g12 * e2) / dg
        f2 = (g11 * e2 - g12 * e1) / dg
        if f1 >= 0.0 and f2 >= 0.0:
            return f1, f2
    if on1 and e1 > 0.0 and (not on2 or g12 * (e1 / g11) - e2 >= 0.0):
        return e1 / g11, 0.0
    if on2 and e2 > 0.0 and (not on1 or g12 * (e2 / g22) - e1 >= 0.0):
        return 0.0, e2 / g22
    return 0.0, 0.0


@nb.njit(**_JIT)
def _stop_sign(q, dq, q_min, q_max):  # pragma: no cover - compiled
    """+1 on (or past) the lower stop, -1 on the upper one, 0 inside the range or leaving the stop."""
    if q <= q_min and dq <= 0.0:
        return 1.0
    if q >= q_max and dq >= 0.0:
        return -1.0
    return 0.0


@nb.njit(**_JIT)
def _step_one(x, u_cmd, mus, sc, dt, n_sub, out):  # pragma: no cover - compiled
    """Advance one arm state x (10,) by dt with n_sub Euler sub-steps; result into out (10,).

    Activations are integrated in place in ``out[4:]`` (no allocation per call).
    """
    a_m, b_m, d_m = sc[S_MASS_A], sc[S_MASS_B], sc[S_MASS_D]
    inv_t_act, inv_t_deact = 1.0 / sc[S_T_ACT], 1.0 / sc[S_T_DEACT]
    width, a_hill, g_max = sc[S_FL_WIDTH], sc[S_FV_A_HILL], sc[S_FV_G_MAX]
    slack, k_pe, cap = sc[S_PEE_SLACK], sc[S_PEE_STIFFNESS], sc[S_PEE_CAP]
    q_opt1, q_opt2 = sc[S_Q_OPT1], sc[S_Q_OPT2]
    q_min1, q_min2, q_max1, q_max2 = sc[S_Q_MIN1], sc[S_Q_MIN2], sc[S_Q_MAX1], sc[S_Q_MAX2]
    damping = sc[S_JOINT_DAMPING]
    rigid = sc[S_STOP_MODEL] == 0.0
    soft = sc[S_STOP_MODEL] == 2.0
    # MuJoCo's "refsafe": the time constant is never below two integration steps
    tc = max(sc[S_LIMIT_TIMECONST], 2.0 * dt / n_sub)
    zeta, dmin, dmax = sc[S_LIMIT_DAMPRATIO], sc[S_LIMIT_DMIN], sc[S_LIMIT_DMAX]
    lim_width, lim_mid, lim_power = sc[S_LIMIT_WIDTH], sc[S_LIMIT_MID], sc[S_LIMIT_POWER]
    ecc = a_hill * (g_max - 1.0) / (a_hill + 1.0)  # eccentric constant c / V_max
    h = dt / n_sub
    q1, q2, dq1, dq2 = x[0], x[1], x[2], x[3]
    for i in range(6):
        out[4 + i] = x[4 + i]
    for _ in range(n_sub):
        tau1 = 0.0
        tau2 = 0.0
        e1 = q1 - q_opt1
        e2 = q2 - q_opt2
        for i in range(6):
            f_max, l_opt, v_max = mus[i, M_F_MAX], mus[i, M_L_OPT], mus[i, M_V_MAX]
            r1, r2 = mus[i, M_R_SHOULDER], mus[i, M_R_ELBOW]
            l_norm = (l_opt - (r1 * e1 + r2 * e2)) / l_opt
            v = -(r1 * dq1 + r2 * dq2)
            z = (l_norm - 1.0) / width
            f_l = math.exp(-(z * z))
            if v < 0.0:
                f_v = (v_max + v) / (v_max - v / a_hill)
                if f_v < 0.0:
                    f_v = 0.0
            else:
                c = v_max * ecc
                f_v = (g_max * v + c) / (v + c)
            stretch = l_norm - slack
            f_p = 0.0
            if stretch > 0.0:
                f_p = k_pe * stretch * stretch
                if f_p > cap:
                    f_p = cap
            force = f_max * (out[4 + i] * f_l * f_v + f_p)
            tau1 += r1 * force
            tau2 += r2 * force
        c2 = math.cos(q2)
        hs = b_m * math.sin(q2)
        tau1 += hs * (2.0 * dq1 * dq2 + dq2 * dq2)  # minus the Coriolis term c1 = -h (...)
        tau2 -= hs * dq1 * dq1
        tau1 -= damping * dq1  # joint viscous damping (0 by default: exactly no change)
        tau2 -= damping * dq2
        m11 = a_m + 2.0 * b_m * c2
        m12 = d_m + b_m * c2
        det = m11 * d_m - m12 * m12
        ddq1 = (d_m * tau1 - m12 * tau2) / det
        ddq2 = (m11 * tau2 - m12 * tau1) / det
        if soft:
            # soft joint limits, MuJoCo's constraint model: forces f >= 0 along the violated limits with
            # (A + R) f = a_ref - a0, A = J M^-1 J^T, R = diag((1 - d) / d * A_jj) (docs/model.md)
            i11, i12, i22 = d_m / det, -m12 / det, m11 / det
            s1, d1, e1 = _limit_row(q1, dq1, ddq1, q_min1, q_max1, tc, zeta, dmin, dmax, lim_width, lim_mid,
                                    lim_power)
            s2, d2, e2 = _limit_row(q2, dq2, ddq2, q_min2, q_max2, tc, zeta, dmin, dmax, lim_width, lim_mid,
                                    lim_power)
            g11 = i11 / d1  # A_11 + R_11 = A_11 / d
            g22 = i22 / d2
            g12 = s1 * s2 * i12
            f1, f2 = _limit_forces(s1 != 0.0, s2 != 0.0, g11, g12, g22, e1, e2)
            tc1, tc2 = s1 * f1, s2 * f2  # joint torques of the limits
            ddq1 += i11 * tc1 + i12 * tc2
            ddq2 += i12 * tc1 + i22 * tc2
        elif rigid:
            # rigid stops: a joint on its stop and not leaving it is held by a force lambda >= 0; the
            # constrained accelerations solve the LCP with G = S M^-1 S, e = -s ddq0 (docs/model.md)
            if q1 <= q_min1 or q1 >= q_max1 or q2 <= q_min2 or q2 >= q_max2:
                s1 = _stop_sign(q1, dq1, q_min1, q_max1)
                s2 = _stop_sign(q2, dq2, q_min2, q_max2)
                i11, i12, i22 = d_m / det, -m12 / det, m11 / det
                f1, f2 = _limit_forces(s1 != 0.0, s2 != 0.0, i11, s1 * s2 * i12, i22, -s1 * ddq1, -s2 * ddq2)
                tc1, tc2 = s1 * f1, s2 * f2
                ddq1 += i11 * tc1 + i12 * tc2
                ddq2 += i12 * tc1 + i22 * tc2
                if f1 > 0.0:
                    ddq1 = 0.0  # a held joint does not move (exactly, not to rounding)
                if f2 > 0.0:
                    ddq2 = 0.0
        # forward Euler: positions advance with the old velocities
        q1 += h * dq1
        q2 += h * dq2
        dq1 += h * ddq1
        dq2 += h * ddq2
        for i in range(6):
            ui = u_cmd[i]
            ui = 0.0 if ui < 0.0 else (1.0 if ui > 1.0 else ui)
            ai = out[4 + i]
            ai = ai + h * ((ui - ai) * (ui * inv_t_act + (1.0 - ui) * inv_t_deact))
            out[4 + i] = 0.0 if ai < 0.0 else (1.0 if ai > 1.0 else ai)
        if soft:
            continue
        if rigid:
            # inelastic impact on the rigid stops: clamp q, then impulses P >= 0 through M remove the
            # outward velocities (the LCP with e = -s dq at the new posture)
            if q1 <= q_min1 or q1 >= q_max1 or q2 <= q_min2 or q2 >= q_max2:
                q1 = q_min1 if q1 < q_min1 else (q_max1 if q1 > q_max1 else q1)
                q2 = q_min2 if q2 < q_min2 else (q_max2 if q2 > q_max2 else q2)
                s1 = _stop_sign(q1, dq1, q_min1, q_max1)
                s2 = _stop_sign(q2, dq2, q_min2, q_max2)
                c2 = math.cos(q2)
                m11 = a_m + 2.0 * b_m * c2
                m12 = d_m + b_m * c2
                det = m11 * d_m - m12 * m12
                i11, i12, i22 = d_m / det, -m12 / det, m11 / det
                p1, p2 = _limit_forces(s1 != 0.0, s2 != 0.0, i11, s1 * s2 * i12, i22, -s1 * dq1, -s2 * dq2)
                t1, t2 = s1 * p1, s2 * p2
                dq1 += i11 * t1 + i12 * t2
                dq2 += i12 * t1 + i22 * t2
                if p1 > 0.0:
                    dq1 = 0.0
                if p2 > 0.0:
                    dq2 = 0.0
            continue
        # MotorNet's clamp (reading clamp-stops; inclusive comparisons, docs/model.md#joint-limits)
        if q1 <= q_min1:
            q1 = q_min1
            if dq1 < 0.0:
                dq1 = 0.0
        if q1 >= q_max1:
            q1 = q_max1
            if dq1 > 0.0:
                dq1 = 0.0
        if q2 <= q_min2:
            q2 = q_min2
            if dq2 < 0.0:
                dq2 = 0.0
        if q2 >= q_max2:
            q2 = q_max2
            if dq2 > 0.0:
                dq2 = 0.0
    out[0] = q1
    out[1] = q2
    out[2] = dq1
    out[3] = dq2


@nb.njit(**_JIT)
def step_batch(x, u, mus, sc, dt, n_sub, out):  # pragma: no cover - compiled
    """Step N arms one after another: x (N, 10), u (N, 6) -> out (N, 10)."""
    for k in range(x.shape[0]):
        _step_one(x[k], u[k], mus, sc, dt, n_sub, out[k])


@nb.njit(parallel=True, **_JIT)
def step_batch_parallel(x, u, mus, sc, dt, n_sub, out):  # pragma: no cover - compiled
    """Step N arms spread over numba's threads: x (N, 10), u (N, 6) -> out (N, 10)."""
    for k in nb.prange(x.shape[0]):
        _step_one(x[k], u[k], mus, sc, dt, n_sub, out[k])
