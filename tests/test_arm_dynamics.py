"""Kinematics, integration and behaviour of the arm (docs/model.md)."""

import math

import numpy as np
import pytest
from helpers import jacobian, kinetic_energy

from armrepro.arm import (
    ArmParams,
    derivatives,
    endpoint,
    joint_torques,
    rest_state,
    step,
    step_reference,
)

P = ArmParams()
P_HALF = ArmParams(strength=0.5)
P_CLAMP = ArmParams(joint_stops="clamp")  # MotorNet's clamp (reading clamp-stops): the design notes' stop rule
DEG = math.pi / 180
AD, PD, BRA, TRISH, BIC, TRIL = range(6)


def excite(*muscles, level=1.0):
    u = np.zeros(6)
    u[list(muscles)] = level
    return u


def run(p, q0_deg, u, n_steps, n_sub=20, x0=None):
    x = rest_state(np.radians(q0_deg)) if x0 is None else x0
    for _ in range(n_steps):
        x = step(p, x, u, n_sub=n_sub)
    return x


# --- kinematics ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "q_deg, xy",
    [
        ((20, 20), (0.5622, 0.3247)),
        ((90, 90), (-0.3300, 0.3292)),
        ((20, 90), (0.1965, 0.4227)),
        ((90, 20), (-0.1129, 0.6393)),
        ((55, 55), (0.0760, 0.5798)),
    ],
)
def test_forward_kinematics(q_deg, xy):
    np.testing.assert_allclose(endpoint(P, np.radians(q_deg)), xy, atol=1e-4)


def test_reach_extremes_and_jacobian():
    assert np.linalg.norm(endpoint(P, [0.3, 0.0])) == pytest.approx(0.6592, abs=1e-4)
    assert np.linalg.norm(endpoint(P, [0.3, 160 * DEG])) == pytest.approx(0.1145, abs=1e-4)
    rng = np.random.default_rng(0)
    q = rng.uniform(0, 2.5, size=(50, 2))
    eps = 1e-6
    for j in range(2):
        d = np.zeros(2)
        d[j] = eps
        fd = (endpoint(P, q + d) - endpoint(P, q - d)) / (2 * eps)
        np.testing.assert_allclose(jacobian(P, q)[..., j], fd, atol=1e-6)


# --- compiled kernel vs numpy reference, batching -----------------------------------------
def random_states(rng, n):
    x = np.zeros((n, 10))
    x[:, :2] = rng.uniform([0.2, 0.2], [2.2, 2.6], size=(n, 2))
    x[:, 2:4] = rng.normal(0, 3, size=(n, 2))
    x[:, 4:] = rng.uniform(0, 1, size=(n, 6))
    return x


@pytest.mark.parametrize("n_sub", [1, 5, 20])
def test_kernel_matches_numpy_reference(n_sub):
    rng = np.random.default_rng(1)
    x, u = random_states(rng, 200), rng.uniform(-0.2, 1.2, size=(200, 6))  # u is clipped
    np.testing.assert_allclose(step(P, x, u, n_sub=n_sub), step_reference(P, x, u, n_sub), rtol=1e-9,
                               atol=1e-9)


def test_batched_step_equals_single_steps():
    rng = np.random.default_rng(2)
    x, u = random_states(rng, 300), rng.uniform(0, 1, size=(300, 6))
    serial = np.stack([step(P, x[k], u[k]) for k in range(300)])
    np.testing.assert_array_equal(step(P, x, u, parallel=True), serial)
    np.testing.assert_array_equal(step(P, x, u, parallel=False), serial)
    # leading axes broadcast and keep their shape
    assert step(P, x.reshape(3, 100, 10), u[0]).shape == (3, 100, 10)
    np.testing.assert_array_equal(step(P, x.reshape(3, 100, 10), u.reshape(3, 100, 6)).reshape(300, 10),
                                  serial)


def test_step_does_not_modify_input_and_checks_shapes():
    x = rest_state(np.radians([55, 55]))
    x0 = x.copy()
    step(P, x, np.ones(6))
    np.testing.assert_array_equal(x, x0)
    with pytest.raises(ValueError, match="last axis 10"):
        step(P, np.zeros(9), np.zeros(6))
    with pytest.raises(ValueError, match="last axis 6"):
        step(P, np.zeros(10), np.zeros(5))
    with pytest.raises(ValueError, match="n_sub"):
        step(P, np.zeros(10), np.zeros(6), n_sub=0)


# --- behaviour ------------------------------------------------------------------------------
@pytest.mark.parametrize("q0", [(55, 55), (20, 20), (90, 20), (20, 90), (90, 90)])
def test_no_motion_without_activation(q0):
    x0 = rest_state(np.radians(q0))
    x = x0
    for _ in range(100):
        x = step(P, x, np.zeros(6))
    np.testing.assert_array_equal(x, x0)


def test_kinetic_energy_conserved_when_passive():
    x = rest_state(np.radians([55, 55]))
    x[2:4] = (1.0, -1.0)
    ke0 = kinetic_energy(P, x[:2], x[2:4])
    x = run(P, None, np.zeros(6), 25, x0=x)
    assert np.degrees(x[:2]) == pytest.approx([86.4, 14.2], abs=0.1)
    assert abs(kinetic_energy(P, x[:2], x[2:4]) / ke0 - 1) < 1e-3


def test_work_energy_theorem():
    """Kinetic energy after 0.1 s of AD equals the muscle work integrated at the sub-steps."""
    x = rest_state(np.radians([55, 55]))
    u = excite(AD)
    h = P.dt / 20
    work = 0.0
    for _ in range(5 * 20):
        work += h * joint_torques(P, x[:2], x[2:4], x[4:]) @ x[2:4]
        x = x + h * derivatives(P, x, u)  # the same forward Euler sub-step as the simulator
        x[4:] = np.clip(x[4:], 0, 1)
    ke = kinetic_energy(P, x[:2], x[2:4])
    assert ke == pytest.approx(5.33, abs=0.01)
    assert work == pytest.approx(ke, rel=0.02)
    # the sub-stepped integrator gives the same state
    np.testing.assert_allclose(x, run(P, (55, 55), u, 5), rtol=1e-9, atol=1e-9)


def test_activation_response():
    x = rest_state(np.radians([55, 55]))
    assert step(P, x, np.ones(6))[4:] == pytest.approx(np.full(6, 0.878423), abs=1e-6)
    x[4:] = 1.0
    assert step(P, x, np.zeros(6))[4:] == pytest.approx(np.full(6, 0.6027), abs=1e-4)
    x = rest_state(np.radians([55, 55]))
    x = run(P, None, np.full(6, 0.5), 10, x0=x)
    np.testing.assert_allclose(x[4:], 0.5, atol=1e-5)


# --- regression trajectories (independent implementation of docs/model.md) --
def test_regression_r1():
    x = run(P, (55, 55), excite(AD), 5)
    np.testing.assert_allclose(x[:2], [1.360984, 0.182743], atol=1e-6)
    np.testing.assert_allclose(x[2:4], [8.77545, -18.40491], atol=1e-4)
    np.testing.assert_allclose(endpoint(P, x[:2]), [0.07750, 0.65188], atol=1e-5)


def test_regression_r2():
    x = run(P, (30, 80), np.full(6, 0.5), 10)
    np.testing.assert_allclose(x[:2], [0.714147, 0.832734], atol=1e-6)
    np.testing.assert_allclose(x[2:4], [1.26794, -3.28654], atol=1e-4)


def test_regression_r3():
    x = run(P_HALF, (55, 55), excite(BRA, BIC), 5)
    np.testing.assert_allclose(x[:2], [0.834002, 1.759407], atol=1e-6)
    np.testing.assert_allclose(x[2:4], [-0.63184, 12.78157], atol=1e-4)


def test_regression_r4():
    """R4 ends on the elbow stop; its figures were computed with the clamp, the stop rule they were written for."""
    x = run(P_CLAMP, (80, 30), excite(PD, TRIL), 5)
    x = run(P_CLAMP, None, np.zeros(6), 5, x0=x)
    np.testing.assert_allclose(x[:2], [0.761672, 0.0], atol=1e-6)
    np.testing.assert_allclose(x[2:4], [-5.19144, 0.0], atol=1e-4)
    assert x[4 + PD] == pytest.approx(0.079515, abs=1e-6)
    assert x[4 + TRIL] == pytest.approx(0.079515, abs=1e-6)


@pytest.mark.parametrize(
    "muscles, q0",
    [((BRA,), (55, 20)), ((AD, BRA, BIC), (20, 20)), ((AD,), (20, 55)), ((TRISH,), (55, 90))],
)
def test_peak_hand_speed(muscles, q0):
    def peak(p):
        x, best = rest_state(np.radians(q0)), 0.0
        for _ in range(15):  # 0.3 s
            x = step(p, x, excite(*muscles))
            best = max(best, float(np.linalg.norm(jacobian(p, x[:2]) @ x[2:4])))
        return best

    full, half = peak(P), peak(P_HALF)
    assert 2.0 < full < 25.0
    assert 0.6 < half / full < 0.9


# --- integration stability ----------------------------------------------------------------
def test_random_excitation_stays_bounded():
    rng = np.random.default_rng(3)
    x = rest_state(np.radians(rng.uniform(20, 90, size=(20, 2))))
    max_speed = 0.0
    for _ in range(500):
        x = step(P, x, rng.uniform(0, 1, size=(20, 6)))
        assert np.all(np.isfinite(x))
        max_speed = max(max_speed, float(np.abs(x[:, 2:4]).max()))
    assert np.all((x[:, 4:] >= 0) & (x[:, 4:] <= 1))
    assert max_speed < 40.0


def test_substeps_converge_and_single_step_does_not():
    """Hand position after 0.3 s of random excitation vs a 0.05 ms Euler reference."""
    rng = np.random.default_rng(4)
    x0 = rest_state(np.radians(rng.uniform(20, 90, size=(100, 2))))
    u = rng.uniform(0, 1, size=(15, 100, 6))

    def hand(n_sub):
        x = x0
        for k in range(15):
            x = step(P, x, u[k], n_sub=n_sub)
        return endpoint(P, x[:, :2])

    ref = hand(400)
    err = {n: np.median(np.linalg.norm(hand(n) - ref, axis=1)) for n in (1, 20)}
    assert err[20] < 0.002  # m
    assert err[1] > 0.02


def test_cocontraction_chatter_only_without_substeps():
    """Full co-contraction from (55, 55): the single 20 ms step reverses the elbow velocity."""

    def elbow_velocities(n_sub):
        x, v = rest_state(np.radians([55, 55])), []
        for _ in range(50):
            x = step(P, x, np.ones(6), n_sub=n_sub)
            v.append(x[3])
        return np.array(v)

    for n_sub in (10, 20):
        v = elbow_velocities(n_sub)
        assert np.sum(v[1:] * v[:-1] < 0) == 0  # no strict reversal
        assert np.sum(np.sign(v[1:]) != np.sign(v[:-1])) <= 1  # at most the arrival on a stop
    v = elbow_velocities(1)
    before_stop = v[: np.argmax(v == 0.0)]
    assert np.sum(before_stop[1:] * before_stop[:-1] < 0) >= len(before_stop) // 2


def test_relaxed_release_from_corner_is_bounded_by_passive_cap():
    x = rest_state(np.array(P.q_max))
    speeds = []
    for _ in range(50):
        x = step(P, x, np.zeros(6))
        speeds.append(np.abs(x[2:4]).max())
    assert 20.0 < max(speeds) < 60.0


@pytest.mark.parametrize("strength, expected, tol", [(1.0, -536.0, 30.0), (0.5, -268.0, 15.0)])
def test_fastest_eigenvalue(strength, expected, tol):
    """Numerical linearisation at a = u = 1 over the joint-limit box (docs/model.md#integration-and-sub-steps).

    It is the free arm's: under the clamp the stops add nothing to the derivative, also on the box's edges.
    """
    p = ArmParams(strength=strength, joint_stops="clamp")

    def fastest(q):
        x0 = rest_state(q)
        x0[4:] = 1.0
        jac = np.empty((10, 10))
        for i in range(10):
            d = np.zeros(10)
            d[i] = 1e-6
            jac[:, i] = (derivatives(p, x0 + d, np.ones(6)) - derivatives(p, x0 - d, np.ones(6))) / 2e-6
        return np.linalg.eigvals(jac).real.min()

    grid = [np.radians([a, b]) for a in range(0, 141, 10) for b in range(0, 161, 5)]
    assert min(fastest(q) for q in grid) == pytest.approx(expected, abs=tol)


def test_joint_stops_hold():
    rng = np.random.default_rng(5)
    x = random_states(rng, 500)
    x[:, 2:4] *= 5  # drive into the stops
    q_min, q_max = np.array(P.q_min), np.array(P.q_max)
    for _ in range(20):
        x = step(P, x, rng.uniform(0, 1, size=(500, 6)))
        q, dq = x[:, :2], x[:, 2:4]
        assert np.all((q >= q_min) & (q <= q_max))
        assert not np.any((q == q_min) & (dq < 0))
        assert not np.any((q == q_max) & (dq > 0))
    assert np.any(x[:, :2] == q_min) or np.any(x[:, :2] == q_max)  # stops were actually hit


# --- joint damping (reading joint-damping) ----------------------------------------------------------
P_DAMPED = ArmParams(joint_damping=1.0)


def test_damping_adds_minus_b_dq_to_the_joint_torques():
    from armrepro.arm import mass_matrix

    x = rest_state(np.radians([55, 55]))
    x[2:4] = (1.0, -2.0)  # relaxed (a = 0): no muscle force in the target box
    extra = derivatives(P_DAMPED, x, np.zeros(6))[2:4] - derivatives(P, x, np.zeros(6))[2:4]
    np.testing.assert_allclose(extra, np.linalg.solve(mass_matrix(P, x[1]), -1.0 * x[2:4]), rtol=1e-12)


def test_damped_kernel_matches_numpy_reference():
    rng = np.random.default_rng(2)
    x, u = random_states(rng, 100), rng.uniform(0, 1, size=(100, 6))
    np.testing.assert_allclose(step(P_DAMPED, x, u), step_reference(P_DAMPED, x, u, 20), rtol=1e-9, atol=1e-9)
    assert not np.allclose(step(P_DAMPED, x, u), step(P, x, u))


def test_damping_dissipates_b_times_the_squared_joint_speed():
    fine = ArmParams(joint_damping=1.0, dt=0.001)  # one 1 ms Euler step = one sub-step of the 20 ms step
    x = rest_state(np.radians([55, 55]))
    x[2:4] = (1.0, -1.0)
    ke0 = kinetic_energy(fine, x[:2], x[2:4])
    dissipated = 0.0
    for _ in range(500):  # 0.5 s relaxed
        x_next = step(fine, x, np.zeros(6), n_sub=1)
        dissipated += 1.0 * 0.5 * (np.sum(x[2:4] ** 2) + np.sum(x_next[2:4] ** 2)) * fine.dt  # b |dq|^2, trapezoid
        x = x_next
    lost = ke0 - kinetic_energy(fine, x[:2], x[2:4])
    assert lost == pytest.approx(dissipated, rel=0.005) and lost > 0.1 * ke0


def test_damping_must_be_non_negative():
    with pytest.raises(ValueError, match="joint_damping"):
        ArmParams(joint_damping=-1.0)


# --- soft joint limits (reading soft-joint-limits) --------------------------------------------------
P_SOFT = ArmParams(joint_stops="soft")  # MuJoCo's solref default 0.02 s; solimp (0.9, 0.95, 0.001, 0.5, 2)


def test_soft_limit_impedance_follows_mujocos_sigmoid():
    from armrepro.arm.dynamics import impedance

    d = impedance(P_SOFT, np.array([0.0, 0.00025, 0.0005, 0.00075, 0.001, 0.5]))
    # x = r / width; y = 2 x^2 below the midpoint 0.5, 1 - 2 (1 - x)^2 above; d = 0.9 + 0.05 y
    np.testing.assert_allclose(d, [0.9, 0.90625, 0.925, 0.94375, 0.95, 0.95], rtol=1e-12)


def test_one_violated_limit_gives_mujocos_one_dimensional_blend():
    """Past one limit the joint's acceleration is (1 - d) a0 + d a_ref (MuJoCo's soft constraint), a_ref = -b v - k r."""
    from armrepro.arm import mass_matrix

    x = rest_state(np.radians([55.0, 0.0]))
    x[1] = -0.01  # the elbow 0.01 rad past its lower stop (0), moving outward
    x[3] = -0.5
    free = derivatives(P_CLAMP, x, np.zeros(6))  # the clamp acts after a step, not on the derivative
    soft = derivatives(P_SOFT, x, np.zeros(6))
    d, tc = 0.95, 0.02  # |r| = 10 widths: d = d_max
    a_ref = -2.0 / (d * tc) * x[3] - d / (d * d * tc * tc) * x[1]
    assert soft[3] == pytest.approx((1 - d) * free[3] + d * a_ref, rel=1e-12)
    # the shoulder feels the elbow's limit torque through the mass matrix: tau = (0, f)
    f = np.linalg.solve(mass_matrix(P, x[1]), [0.0, 1.0])
    scale = (soft[3] - free[3]) / f[1]
    np.testing.assert_allclose(soft[2:4] - free[2:4], scale * f, rtol=1e-12)
    np.testing.assert_array_equal(soft[:2], free[:2])
    np.testing.assert_array_equal(soft[4:], free[4:])


def test_a_soft_limit_only_pushes():
    x = rest_state(np.radians([55.0, 0.0]))
    x[1], x[3] = -0.001, 40.0  # past the stop, but leaving it fast: no force would be needed
    np.testing.assert_array_equal(derivatives(P_SOFT, x, np.zeros(6)), derivatives(P_CLAMP, x, np.zeros(6)))
    inside = rest_state(np.radians([55.0, 55.0]))
    np.testing.assert_array_equal(derivatives(P_SOFT, inside, np.ones(6)), derivatives(P_CLAMP, inside, np.ones(6)))


def test_two_violated_limits_solve_the_coupled_lcp():
    from armrepro.arm import mass_matrix
    from armrepro.arm.dynamics import soft_limit_torques

    q, dq = np.array([-0.01, -0.01]), np.array([-1.0, -1.0])  # both joints past their lower stops, moving outward
    m = mass_matrix(P_SOFT, q[1])
    a0 = np.array([5.0, -5.0])  # and pushed outward
    t = soft_limit_torques(P_SOFT, q, dq, a0, m, 0.001)
    # at the upper shoulder stop with the elbow at its lower one, the coupling pushes the elbow back
    # in: there the shoulder's force alone solves the LCP (w_2 = G_21 f_1 - e_2 >= 0), the elbow's is 0
    t_one = soft_limit_torques(P_SOFT, np.array([2.46, -0.01]), np.array([1.0, -1.0]), a0, m, 0.001)
    assert t_one[0] < 0 and t_one[1] == 0
    s = np.array([1.0, 1.0])  # lower stops: the constraint coordinates are q - q_min
    f = s * t
    assert np.all(f > 0)
    minv = np.linalg.inv(m)
    r = q - np.array(P_SOFT.q_min)
    from armrepro.arm.dynamics import impedance

    d = impedance(P_SOFT, -r)
    a_ref = -2.0 / (0.95 * 0.02) * (s * dq) - d / (0.95**2 * 0.02**2) * r
    A = np.outer(s, s) * minv
    G = A + np.diag((1 - d) / d * np.diag(A))
    np.testing.assert_allclose(G @ f, a_ref - s * a0, rtol=1e-10)


def test_soft_limits_kernel_matches_numpy_reference_and_hold_the_arm_near_the_stop():
    rng = np.random.default_rng(5)
    x, u = random_states(rng, 100), rng.uniform(0, 1, size=(100, 6))
    x[:50, 0] = P.q_max[0] - rng.uniform(0.0, 0.02, 50)  # near or at the stops, so the limits act
    x[50:, 1] = P.q_min[1] + rng.uniform(-0.005, 0.01, 50)
    np.testing.assert_allclose(step(P_SOFT, x, u), step_reference(P_SOFT, x, u, 20), rtol=1e-9, atol=1e-9)
    # one Euler step per control step: the time constant is held at 2 h = 40 ms (refsafe)
    np.testing.assert_allclose(step(P_SOFT, x, u, n_sub=1), step_reference(P_SOFT, x, u, 1), rtol=1e-9, atol=1e-9)
    # full shoulder flexion and elbow extension into both stops for 1 s: past them by a little, at rest
    y = rest_state(np.radians([130.0, 10.0]))
    push = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    for _ in range(50):
        y = step(P_SOFT, y, push)
    assert np.degrees(y[0]) - 140.0 == pytest.approx(0.14, abs=0.05)  # measured 0.137 deg past the stop
    assert 0.0 < -np.degrees(y[1]) < 3.0 and np.all(np.abs(y[2:4]) < 1e-3)
    for hard_stops in (P, P_CLAMP):  # the rigid stops and the clamp: exactly on the stops
        hard = rest_state(np.radians([130.0, 10.0]))
        for _ in range(50):
            hard = step(hard_stops, hard, push)
        np.testing.assert_allclose(np.degrees(hard[:2]), [140.0, 0.0])


def test_soft_limit_settings_are_checked():
    for bad in (-0.01, 0.0):
        with pytest.raises(ValueError, match="limit_timeconst"):
            ArmParams(limit_timeconst=bad)
    with pytest.raises(ValueError, match="joint_stops must be one of rigid, clamp, soft"):
        ArmParams(joint_stops="hard")
    with pytest.raises(ValueError, match="limit_solimp"):
        ArmParams(limit_solimp=(0.95, 0.9, 0.001, 0.5, 2.0))


# --- rigid joint stops (the default; docs/model.md, "Joint limits") ---------------------------------
def _kkt_lcp(g: np.ndarray, e: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Independent LCP solve by trying every active set: f >= 0, g f - e >= 0, f (g f - e) = 0."""
    idx = [j for j in range(2) if on[j]]
    for act in ([0, 1], [0], [1], []):
        if not set(act) <= set(idx):
            continue
        f = np.zeros(2)
        if act:
            f[act] = np.linalg.solve(g[np.ix_(act, act)], e[act])
        w = g @ f - e
        if np.all(f >= -1e-12) and all(w[j] >= -1e-9 for j in idx):
            return f
    raise AssertionError("no active set solves the LCP")


def rigid_reference(p: ArmParams, x: np.ndarray, u: np.ndarray, n_sub: int = 20) -> np.ndarray:
    """One control step with rigid stops, written independently of the package: free accelerations from the
    clamp arm's derivative, contact forces and impact impulses by active-set enumeration."""
    from armrepro.arm import mass_matrix

    free_arm = ArmParams(joint_stops="clamp", strength=p.strength)
    x = np.array(x, dtype=float)
    lo, hi, h = np.array(p.q_min), np.array(p.q_max), p.dt / n_sub

    def signs(q, dq):
        return np.array([1.0 if (q[j] <= lo[j] and dq[j] <= 0) else (-1.0 if (q[j] >= hi[j] and dq[j] >= 0) else 0.0)
                         for j in range(2)])

    for _ in range(n_sub):
        f = derivatives(free_arm, x, u)
        s = signs(x[:2], x[2:4])
        minv = np.linalg.inv(mass_matrix(p, x[1]))
        lam = _kkt_lcp(np.outer(s, s) * minv, -s * f[2:4], s != 0)
        ddq = f[2:4] + minv @ (s * lam)
        ddq[lam > 0] = 0.0
        x[:2] += h * x[2:4]
        x[2:4] += h * ddq
        x[4:] = np.clip(x[4:] + h * f[4:], 0.0, 1.0)
        x[:2] = np.clip(x[:2], lo, hi)
        s = signs(x[:2], x[2:4])
        minv = np.linalg.inv(mass_matrix(p, x[1]))
        imp = _kkt_lcp(np.outer(s, s) * minv, -s * x[2:4], s != 0)
        x[2:4] += minv @ (s * imp)
        x[2:4][imp > 0] = 0.0
    return x


def near_stops(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random states on, near or just past the stops, moving either way."""
    x = random_states(rng, n)
    lo, hi = np.array(P.q_min), np.array(P.q_max)
    for j in range(2):
        pick = rng.integers(0, 4, n)
        x[pick == 0, j] = lo[j]
        x[pick == 1, j] = hi[j]
        x[pick == 2, j] = lo[j] + rng.uniform(-0.003, 0.02, (pick == 2).sum())
    x[rng.uniform(size=n) < 0.3, 2] = 0.0
    x[rng.uniform(size=n) < 0.3, 3] = 0.0
    return x


@pytest.mark.parametrize("n_sub", [1, 20])
def test_rigid_stops_kernel_matches_numpy_reference_and_an_independent_solver(n_sub):
    rng = np.random.default_rng(11)
    x, u = near_stops(rng, 150), rng.uniform(0, 1, size=(150, 6))
    got = step(P, x, u, n_sub=n_sub)
    np.testing.assert_allclose(got, step_reference(P, x, u, n_sub), rtol=1e-9, atol=1e-9)
    ref = np.array([rigid_reference(P, x[k], u[k], n_sub) for k in range(len(x))])
    np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-8)
    assert not np.allclose(got, step(P_CLAMP, x, u, n_sub=n_sub))  # the stops were met, and act otherwise


def test_a_locked_elbow_passes_no_elbow_torque_to_the_shoulder():
    """Elbow on its stop (q2 = 0) and pushed into it: M11 ddq1 = tau1 - c1 (c1 = 0 at q2 = 0), ddq2 = 0."""
    x = rest_state(np.radians([55.0, 0.0]))
    x[2] = 1.5
    x[4 + AD], x[4 + TRISH] = 0.4, 1.0
    tau = joint_torques(P, x[:2], x[2:4], x[4:])
    assert tau[1] < 0  # TRIsh extends the elbow, into its stop
    d = derivatives(P, x, np.zeros(6))
    assert d[3] == 0.0
    assert d[2] == pytest.approx(tau[0] / 0.546734, rel=1e-5)  # M11(0) = 0.342495 + 0.204239 (docs/model.md)
    free = derivatives(P_CLAMP, x, np.zeros(6))
    assert abs(free[2] - d[2]) > 10.0  # the clamp's shoulder acceleration is that of the free arm


def test_a_joint_pulled_off_its_stop_leaves_it():
    x = rest_state(np.radians([55.0, 0.0]))
    x[4 + BRA] = 1.0  # flexes the elbow, away from its stop
    np.testing.assert_array_equal(derivatives(P, x, np.zeros(6)), derivatives(P_CLAMP, x, np.zeros(6)))
    y = step(P, x, excite(BRA))
    assert y[1] > 0.0 and y[3] > 0.0


def test_an_impact_on_the_elbow_stop_keeps_the_shoulders_momentum():
    """Inelastic impact: row 1 of M dq is unchanged (no impulse at the shoulder), M11 dq1' = M11 dq1 + M12 dq2."""
    from armrepro.arm.dynamics import apply_rigid_stops

    x = rest_state(np.radians([55.0, 0.0]))
    x[1], x[2], x[3] = -0.001, 1.5, -2.0
    y = apply_rigid_stops(P, x.copy())
    assert y[1] == 0.0 and y[3] == 0.0
    assert y[2] == pytest.approx(1.5 + 0.182531 / 0.546734 * -2.0, rel=1e-5)  # M12(0) / M11(0), docs/model.md
    ke0, ke1 = kinetic_energy(P, np.array([y[0], 0.0]), x[2:4]), kinetic_energy(P, y[:2], y[2:4])
    assert ke1 < ke0  # inelastic: energy is lost
    # both joints driven out at their lower stops: a complementary solution (P >= 0, s dq' >= 0, P s dq' = 0)
    z = rest_state(np.array([-0.001, -0.001]))
    z[2:4] = (-1.0, -0.2)
    w = apply_rigid_stops(P, z.copy())
    np.testing.assert_array_equal(w[:2], [0.0, 0.0])
    from armrepro.arm import mass_matrix

    impulse = mass_matrix(P, 0.0) @ (w[2:4] - z[2:4])
    assert np.all(impulse >= -1e-12) and np.all(w[2:4] >= 0.0) and np.all(np.abs(impulse * w[2:4]) < 1e-12)


def test_triceps_against_the_locked_elbow_leaves_the_shoulder_coasting():
    """Full TRIsh from (55, 55): after the elbow meets its stop no torque acts on the shoulder (TRIsh is monoarticular,
    the others are relaxed in the box), so the shoulder coasts at the speed the impact gave it."""
    x = rest_state(np.radians([55.0, 55.0]))
    states = []
    for _ in range(15):
        x = step(P, x, excite(TRISH))
        states.append(x)
    locked = [s for s in states if s[1] == 0.0]
    assert len(locked) >= 5
    speeds = [s[2] for s in locked]
    np.testing.assert_allclose(speeds, speeds[0], rtol=1e-9)
    assert all(s[3] == 0.0 for s in locked)
    assert np.degrees(states[-1][0]) < 80.0  # the clamp sends the shoulder to its stop at 140 degrees
