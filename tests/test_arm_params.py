"""Constants, mass matrix, isometric torques and muscle-curve identities (docs/model.md)."""

import math

import numpy as np
import pytest

from armrepro.arm import (
    ArmParams,
    force_length,
    force_velocity,
    joint_torques,
    mass_matrix,
    passive_force,
)

P = ArmParams()
DEG = math.pi / 180


def test_segment_constants_from_winter_ratios():
    expected = {
        "upper_arm_length": 0.32922,
        "forearm_length": 0.25842,
        "hand_length": 0.19116,
        "upper_arm_mass": 2.240,
        "forearm_mass": 1.760,
        "upper_arm_com": 0.14354,
        "forearm_com": 0.17624,
        "upper_arm_inertia": 0.025173,
        "forearm_inertia": 0.025743,
    }
    for name, value in expected.items():
        assert getattr(P, name) == pytest.approx(value, rel=2e-5), name
    # exact formula, not a typed-in rounded value
    assert P.upper_arm_inertia == 0.028 * 80 * (0.322 * 0.186 * 1.77) ** 2


def test_muscle_table():
    assert P.f_max == pytest.approx((681.55, 681.55, 583.76, 1555.28, 849.29, 777.64), abs=0.01)
    assert P.f_max[0] == 2044.65 / 3
    assert P.v_max == pytest.approx([1.280, 1.280, 1.028, 0.877, 1.422, 0.877])
    np.testing.assert_allclose(ArmParams(strength=0.5).f_max_scaled, 0.5 * P.f_max_scaled)


@pytest.mark.parametrize(
    "q2_deg, expected",
    [
        (0.0, [[0.546734, 0.182531], [0.182531, 0.080411]]),
        (90.0, [[0.342495, 0.080411], [0.080411, 0.080411]]),
        (160.0, [[0.150573, -0.015550], [-0.015550, 0.080411]]),
    ],
)
def test_mass_matrix_values(q2_deg, expected):
    np.testing.assert_allclose(mass_matrix(P, q2_deg * DEG), expected, atol=1e-6)


def test_mass_matrix_symmetric_positive_definite():
    q2 = np.linspace(0, 160 * DEG, 321)
    m = mass_matrix(P, q2)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    eig = np.linalg.eigvalsh(m)
    assert eig.min() > 0
    assert eig.min() == pytest.approx(0.0175, abs=2e-4)  # at q2 = 0
    assert np.argmin(eig[:, 0]) == 0


def _isometric(strength, q_deg):
    p = ArmParams(strength=strength)
    q = np.radians(q_deg)
    per_muscle = []
    for i in range(6):
        a = np.zeros(6)
        a[i] = 1.0
        per_muscle.append(joint_torques(p, q, np.zeros(2), a))
    return np.array(per_muscle)


def test_isometric_torques_at_optimal_posture():
    tau = _isometric(1.0, [55, 55])
    expected = [(27.262, 0), (-27.262, 0), (0, 14.594), (0, -38.882), (23.780, 23.780), (-27.217, -27.217)]
    np.testing.assert_allclose(tau, expected, atol=1e-3)
    groups = _groups(tau)
    np.testing.assert_allclose(groups, [51.04, 54.48, 38.37, 66.10], atol=5e-3)
    np.testing.assert_allclose(_isometric(0.5, [55, 55]), 0.5 * tau, rtol=1e-12)


def _groups(tau):
    """Shoulder flexion, shoulder extension, elbow flexion, elbow extension totals [N m]."""
    sh, el = tau[:, 0], tau[:, 1]
    return [sh[sh > 0].sum(), -sh[sh < 0].sum(), el[el > 0].sum(), -el[el < 0].sum()]


def test_isometric_torques_off_optimum():
    np.testing.assert_allclose(_groups(_isometric(1.0, [20, 20])), [45.4, 39.8, 34.4, 51.0], atol=0.06)


def test_curve_identities():
    vmax = 1.28
    assert force_length(np.array(1.0)) == 1.0
    assert force_velocity(0.0, vmax) == 1.0
    assert force_velocity(-vmax, vmax) == 0.0
    assert force_velocity(-3 * vmax, vmax) == 0.0  # clamped, never negative
    assert force_velocity(1e9, vmax) == pytest.approx(1.4, rel=1e-6)
    eps = 1e-7
    right = (force_velocity(eps, vmax) - 1.0) / eps
    left = (1.0 - force_velocity(-eps, vmax)) / eps
    assert right == pytest.approx(5 / vmax, rel=1e-5)
    assert left == pytest.approx(5 / vmax, rel=1e-5)
    np.testing.assert_array_equal(passive_force(np.array([0.2, 1.0, 1.5])), 0.0)
    assert passive_force(np.array(1.75)) == pytest.approx(1.0)
    assert passive_force(np.array(2.3)) == 1.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"strength": 0.0}, "strength"),
        ({"strength": float("nan")}, "strength"),
        ({"f_max": (1.0,) * 5}, "f_max needs one entry per muscle"),
        ({"q_min": (1.0, 0.0), "q_max": (0.5, 1.0)}, "joint 1"),
        ({"fv_g_max": 0.9}, "fv_g_max"),
    ],
)
def test_invalid_params_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ArmParams(**kwargs)


def test_params_frozen_and_hashable():
    with pytest.raises(AttributeError):
        P.strength = 0.5  # type: ignore[misc]
    assert hash(ArmParams()) == hash(ArmParams())


def test_kernel_layout_is_by_name() -> None:
    """``packed`` follows the kernel's name tuples; each index constant names its own slot."""
    from armrepro.arm import kernel

    p = ArmParams(strength=0.5, t_act=0.013)
    mus, sc = p.packed
    scalars, cols = p.kernel_scalars(), p.kernel_muscle_columns()
    assert sc.shape == (len(kernel.SCALARS),) and mus.shape == (6, len(kernel.MUSCLE_COLUMNS))
    for name, value in scalars.items():
        assert sc[getattr(kernel, "S_" + name.upper())] == value, name
    for name, column in cols.items():
        np.testing.assert_array_equal(mus[:, getattr(kernel, "M_" + name.upper())], column)
    assert sc[kernel.S_T_ACT] == 0.013 and mus[0, kernel.M_F_MAX] == 0.5 * p.f_max[0]
