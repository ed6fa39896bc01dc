"""The success/dwell rule on crafted flag sequences, and the target statistics (docs/task.md)."""

import math

import numpy as np
import pytest

from armrepro.arm import ArmParams, endpoint
from armrepro.task.protocol import reach_outcome, sample_goals

N = 51  # samples t = 0, 0.02, ..., 1.0 s


def flags(*inside_ranges):
    """Flags for t_k = 0.02 k, True for k in each [start, stop) range."""
    f = np.zeros(N, dtype=bool)
    for start, stop in inside_ranges:
        f[start:stop] = True
    return f


def test_never_inside_fails():
    success, ttt = reach_outcome(flags())
    assert not success and math.isnan(ttt)


def test_already_inside_at_start_and_holding():
    assert reach_outcome(flags((0, N))) == (True, 0.0)
    # exactly the dwell from t = 0: samples 0..5 cover 0.1 s
    assert reach_outcome(flags((0, 6))) == (True, 0.0)


def test_one_sample_short_of_the_dwell_fails():
    assert reach_outcome(flags((10, 15)))[0] is False  # 5 samples = 0.08 s inside
    success, ttt = reach_outcome(flags((10, 16)))  # 6 samples = 0.1 s inside
    assert success and ttt == pytest.approx(0.2)


def test_enter_leave_enter_counts_the_second_entry():
    success, ttt = reach_outcome(flags((5, 9), (20, 30)))
    assert success and ttt == pytest.approx(0.4)


def test_dwell_completing_exactly_at_timeout():
    success, ttt = reach_outcome(flags((45, 51)))
    assert success and ttt == pytest.approx(0.9)
    assert reach_outcome(flags((46, 51)))[0] is False  # would need t = 1.02 s
    # samples beyond the timeout are ignored
    extra = np.concatenate([flags((46, 51)), [True, True]])
    assert reach_outcome(extra)[0] is False


def test_time_to_target_bounded_by_timeout_minus_dwell():
    rng = np.random.default_rng(0)
    for _ in range(500):
        f = rng.random(N) < 0.8
        success, ttt = reach_outcome(f)
        if success:
            assert 0.0 <= ttt <= 0.9 + 1e-12


def test_other_dwell_and_timeout():
    f = np.zeros(101, dtype=bool)
    f[90:101] = True
    assert reach_outcome(f, dt=0.02, dwell=0.2, timeout=2.0) == (True, pytest.approx(1.8))


@pytest.mark.parametrize(
    "kwargs, match",
    [({"dwell": 0.03}, "dwell"), ({"timeout": 0.99}, "timeout"), ({"dwell": 2.0}, "cannot exceed"),
     ({"dt": 0.0}, "dt")],
)
def test_bad_protocol_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        reach_outcome(flags(), **kwargs)


def test_consecutive_target_separation_statistics():
    """Independent goals in [20, 90] deg^2: separation 27 +- 17 cm as reported by the paper."""
    p = ArmParams()
    rng = np.random.default_rng(0)
    lo, hi = math.radians(20), math.radians(90)
    g1, g2 = sample_goals(rng, lo, hi, 200_000), sample_goals(rng, lo, hi, 200_000)
    d = np.linalg.norm(endpoint(p, g1) - endpoint(p, g2), axis=1)
    assert d.mean() == pytest.approx(0.270, abs=0.003)
    assert d.std() == pytest.approx(0.170, abs=0.003)
    assert np.median(d) == pytest.approx(0.237, abs=0.003)
    assert np.mean(d < 0.075) == pytest.approx(0.10, abs=0.01)
