"""The paper's evaluation rule (Crowder et al. 2021, section II.D) and target sampling.

Time convention
---------------
A reach has ``n = timeout / dt`` control steps. ``in_target_flags[k]`` says whether the hand
endpoint is inside the target region at time ``t_k = k * dt`` after the reach began, so
``flags[0]`` is the start posture (the end of the previous reach, before any action of this one)
and ``flags[k]`` for k >= 1 is the state after the k-th control step; a full reach gives
``n + 1`` flags (t = 0, 0.02, ..., 1.0 s).

A reach **succeeds** when the hand is inside at every sample of an interval of length ``dwell``,
``t_j, t_j + dt, ..., t_j + dwell`` (``dwell / dt + 1`` consecutive samples), that ends no later
than ``timeout``. Its **time to target** is ``t_j`` of the first such interval: the time the hand
entered the region for the dwell that counted, so 0 <= time_to_target <= timeout - dwell
(0.9 s for the paper's 1 s / 0.1 s). A target that spawns on top of the hand and holds it gives
time to target 0, as in the paper's early training. Unsuccessful reaches have no time to target
(NaN).
"""

from __future__ import annotations

import math

import numpy as np

_TOL = 1e-9


def _steps(duration: float, dt: float, name: str) -> int:
    """Number of control steps in ``duration``; it must be a whole multiple of dt."""
    n = duration / dt
    k = int(round(n))
    if k < 0 or abs(n - k) > 1e-6:
        raise ValueError(f"{name}={duration!r} s must be a non-negative whole multiple of dt={dt!r} s")
    return k


def reach_outcome(
    in_target_flags: np.ndarray | list[bool],
    dt: float = 0.02,
    dwell: float = 0.1,
    timeout: float = 1.0,
) -> tuple[bool, float]:
    """(success, time to target [s]) of one reach from its per-sample in-target flags.

    ``in_target_flags[k]`` is the state at t = k dt (k = 0 is the start posture); see the
    module docstring for the exact rule. Samples after ``timeout`` are ignored; a reach that
    ended early (fewer flags) can only succeed within the samples it has.
    """
    if not dt > 0.0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    n_dwell = _steps(dwell, dt, "dwell")
    n_timeout = _steps(timeout, dt, "timeout")
    if n_dwell > n_timeout:
        raise ValueError(f"dwell {dwell} s cannot exceed timeout {timeout} s")
    flags = np.asarray(in_target_flags, dtype=bool).ravel()[: n_timeout + 1]
    run = 0  # consecutive in-target samples ending at k
    for k, inside in enumerate(flags):
        run = run + 1 if inside else 0
        if run >= n_dwell + 1:
            start = k - n_dwell
            return True, start * dt
    return False, math.nan


def sample_goals(rng: np.random.Generator, low: float, high: float, size: int | None = None) -> np.ndarray:
    """Goal joint angles drawn uniformly and independently in [low, high]^2 [rad], (..., 2)."""
    shape = (2,) if size is None else (size, 2)
    return rng.uniform(low, high, size=shape)
