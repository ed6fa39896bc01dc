"""The public stepping function: one 20 ms control step for one arm or a batch of arms."""

from __future__ import annotations

import numpy as np

from armrepro.arm import kernel
from armrepro.arm.params import N_MUSCLES, STATE_SIZE, ArmParams

#: Batches at least this large are spread over numba's threads.
PARALLEL_MIN_BATCH = 256


def step(
    p: ArmParams,
    x: np.ndarray,
    u: np.ndarray,
    n_sub: int = 20,
    out: np.ndarray | None = None,
    parallel: bool | None = None,
) -> np.ndarray:
    """Advance states x (..., 10) by p.dt under excitations u (..., 6) (clipped to [0, 1]).

    Forward Euler with ``n_sub`` sub-steps (default 20, i.e. 1 ms; ``n_sub=1`` is the
    paper-literal single 20 ms step). Leading axes are batch axes and broadcast between x and u.
    ``parallel`` forces threaded (True) or serial (False) stepping; None picks by batch size.
    Returns a new float64 array (or ``out``).
    """
    if not isinstance(n_sub, (int, np.integer)) or n_sub < 1:
        raise ValueError(f"n_sub must be a positive integer, got {n_sub!r}")
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    if x.shape[-1:] != (STATE_SIZE,):
        raise ValueError(f"state must have last axis {STATE_SIZE} [q1,q2,dq1,dq2,a1..a6], got {x.shape}")
    if u.shape[-1:] != (N_MUSCLES,):
        raise ValueError(f"excitations must have last axis {N_MUSCLES}, got {u.shape}")
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    x2 = np.ascontiguousarray(np.broadcast_to(x, batch + (STATE_SIZE,)).reshape(-1, STATE_SIZE))
    u2 = np.ascontiguousarray(np.broadcast_to(u, batch + (N_MUSCLES,)).reshape(-1, N_MUSCLES))
    if out is None:
        out = np.empty(batch + (STATE_SIZE,), dtype=np.float64)
    elif out.shape != batch + (STATE_SIZE,) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous float64 array of shape {batch + (STATE_SIZE,)}")
    mus, sc = p.packed
    if parallel is None:
        parallel = x2.shape[0] >= PARALLEL_MIN_BATCH
    fn = kernel.step_batch_parallel if parallel else kernel.step_batch
    fn(x2, u2, mus, sc, p.dt, int(n_sub), out.reshape(-1, STATE_SIZE))
    return out


def rest_state(q: np.ndarray) -> np.ndarray:
    """State (..., 10) at joint angles q (..., 2) [rad] with zero velocity and activation."""
    q = np.asarray(q, dtype=np.float64)
    x = np.zeros(q.shape[:-1] + (STATE_SIZE,))
    x[..., :2] = q
    return x
