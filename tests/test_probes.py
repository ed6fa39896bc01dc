"""Physical probes (armrepro.analysis.probes): peak hand speeds of the model's checks, parking, chance success."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from armrepro.analysis.probes import PEAK_PATTERNS, excitation, hand_velocity, main, park, peak_hand_speed
from armrepro.arm import ArmParams, endpoint

# The expected peak speeds of the model checks (docs/model.md, "Physical probes"): peak hand speed [m/s]
# within 0.3 s, s = 1 and s = 0.5. They were computed with its joint-stop rule, MotorNet's clamp (reading clamp-stops).
TABULATED = {"BRA": (5.1, 4.1), "AD+BRA+BIC": (6.6, 5.1), "AD": (9.5, 7.7), "TRIsh": (16.5, 12.8)}
CLAMP = ArmParams(joint_stops="clamp")


def peaks(p: ArmParams, name: str) -> tuple[float, float]:
    muscles, q0 = PEAK_PATTERNS[name]
    return tuple(peak_hand_speed(replace(p, strength=s), excitation(muscles), np.radians(q0))[0] for s in (1.0, 0.5))


@pytest.mark.parametrize("name", list(PEAK_PATTERNS))
def test_peak_hand_speed_reproduces_the_model_checks(name: str) -> None:
    full, half = peaks(CLAMP, name)
    # the documented criterion: 2-25 m/s, and half strength gives 0.6-0.9 of full
    assert 2.0 < full < 25.0 and 0.6 < half / full < 0.9
    # and the tabulated values, within 15 % (the table is rounded and "order of magnitude")
    assert full == pytest.approx(TABULATED[name][0], rel=0.15)
    assert half == pytest.approx(TABULATED[name][1], rel=0.15)


@pytest.mark.parametrize("name", list(PEAK_PATTERNS))
def test_rigid_stops_change_only_the_peaks_reached_after_a_stop(name: str) -> None:
    """BRA and AD+BRA+BIC peak before any joint meets a stop: the stop model cannot change them. AD and TRIsh
    drive a joint onto its stop first; under the clamp the other joint then gets the free arm's acceleration
    and the hand speeds up (the clamp's flaw, docs/model.md); held by the rigid stop it cannot."""
    full, half = peaks(ArmParams(), name)
    clamp_full, clamp_half = peaks(CLAMP, name)
    assert 2.0 < full < 25.0 and 0.6 <= half / full < 0.9
    if name in ("BRA", "AD+BRA+BIC"):
        assert (full, half) == (clamp_full, clamp_half)
    else:
        assert full < 0.6 * clamp_full and half < 0.6 * clamp_half


def test_bra_peak_time_matches_the_table() -> None:
    _, t = peak_hand_speed(ArmParams(), excitation(["BRA"]), np.radians((55.0, 20.0)))
    assert t == pytest.approx(0.20)


def test_excitation_rejects_an_unknown_muscle() -> None:
    with pytest.raises(ValueError, match="unknown muscle 'DELT'"):
        excitation(["DELT"])


def test_relaxed_arm_stays_where_it_starts_and_chance_is_the_overlap_of_targets() -> None:
    p = ArmParams()
    r = park(p, 0.0, n_starts=8, n_targets=2000, duration=1.0)
    rng = np.random.default_rng(0)  # park's own draw of the start postures
    q0 = rng.uniform(math.radians(20.0), math.radians(90.0), size=(8, 2))
    np.testing.assert_array_equal(r.q_final, q0)  # no passive force in the goal box, no gravity
    assert not r.on_stop.any() and np.all(r.speed == 0.0)
    targets = endpoint(p, rng.uniform(math.radians(20.0), math.radians(90.0), size=(2000, 2)))
    expect = (np.linalg.norm(endpoint(p, q0)[:, None] - targets[None], axis=-1) < 0.075).mean(axis=1)
    np.testing.assert_allclose(r.chance, expect)
    assert 0.0 < r.chance_success < 0.3


def test_half_excitation_parks_the_hand_on_the_shoulder_and_elbow_stops_under_the_clamp() -> None:
    r = park(CLAMP, 0.5, n_starts=8, n_targets=500)
    assert r.on_stop.all() and r.chance_success == 0.0
    np.testing.assert_allclose(r.q_final, np.tile([math.radians(140.0), 0.0], (8, 1)), atol=1e-9)


def test_half_excitation_parks_the_hand_on_the_elbow_stop_with_the_shoulder_where_it_was_held() -> None:
    """With rigid stops 0.5 everywhere extends the elbow onto its stop; the shoulder, no longer spun by the elbow's
    torque, settles inside its range where the shoulder muscles balance (about 72 degrees after 5 s), so a parked
    hand holds some targets."""
    r = park(ArmParams(), 0.5, n_starts=16, n_targets=2000)
    assert r.on_stop.all() and np.all(r.q_final[:, 1] == 0.0)
    shoulder = np.degrees(r.q_final[:, 0])
    assert np.all((shoulder > 60.0) & (shoulder < 100.0))
    assert 0.02 < r.chance_success < 0.2 and np.all(r.speed < 0.15)  # still creeping to the balance, slowly


def test_park_rejects_an_excitation_outside_0_1() -> None:
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        park(ArmParams(), 1.5)


def test_cli_prints_both_tables(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--strength", "1"]) == 0
    out = capsys.readouterr().out
    assert "| TRIsh | (55, 90) |" in out and "chance success" in out


def test_strength_is_taken_from_the_params() -> None:
    p = replace(ArmParams(), strength=0.5)
    assert peak_hand_speed(p, excitation(["AD"]), np.radians((20.0, 55.0)))[0] < \
        peak_hand_speed(ArmParams(), excitation(["AD"]), np.radians((20.0, 55.0)))[0]


def test_fixed_controller_acquires_targets_and_reports_its_time() -> None:
    from armrepro.analysis.probes import fixed_controller_reaches

    ok, ttt = fixed_controller_reaches(ArmParams(), n_reaches=20)
    assert ok == 1.0 and 0.0 < ttt < 0.9
    ok_small, _ = fixed_controller_reaches(ArmParams(), n_reaches=20, target_radius=0.005)
    assert ok_small < ok  # the same controller on 5 mm targets: the probe sees the target size


def test_arm_readings_are_those_that_change_the_arm() -> None:
    from armrepro.analysis.probes import arm_readings

    assert arm_readings() == ["baseline", "activation-15-50", "activation-50-66", "clamp-stops", "das3-hill",
                              "euler-single-step", "joint-damping", "soft-joint-limits"]


def test_readings_table_probes_each_reading_arm() -> None:
    from armrepro.analysis.probes import reading_arm, readings_table

    p, n_sub = reading_arm("joint-damping", 0.5)
    assert (p.joint_damping, p.strength, n_sub) == (1.0, 0.5, 20)
    assert reading_arm("euler-single-step")[1] == 1
    rows = {line.split("|")[1].strip(): line for line in readings_table(["baseline", "joint-damping"], (1.0,))
            .splitlines()[2:]}
    ad = {r: float(line.split("|")[3].split("/")[0]) for r, line in rows.items()}
    assert ad["joint-damping"] < 0.8 * ad["baseline"]  # 1 N m s/rad brakes the shoulder's fastest swing (0.74x)
