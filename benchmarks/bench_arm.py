"""Arm and environment throughput: compiled kernel vs the plain-numpy reference, same run.

    python benchmarks/bench_arm.py [--seconds 1.0]

Prints control steps/s of ``ArmReachEnv.step`` (single env, n_sub = 20) and arm-steps/s of the
batched model at N = 1, 64, 1024, for the numba kernel on one thread and on all threads, and for
the numpy reference (``step_reference``) measured in the same process; the ratio is the figure.
Targets (issue 2): env >= 20 000 steps/s; batched >= 1e6 arm-steps/s at N = 1024.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np

from armrepro.arm import ArmParams, rest_state, step, step_reference
from armrepro.task import ArmReachEnv


def rate(fn, items_per_call: int, seconds: float) -> float:
    """Items per second of ``fn`` over at least ``seconds`` of wall time (after one warm-up call)."""
    fn()
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return calls * items_per_call / dt


def bench_env(seconds: float) -> float:
    """Control steps/s of ArmReachEnv.step, resets included, random excitations."""
    env = ArmReachEnv()
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(0, 1, (4096, 6)).astype(np.float32)
    k = [0]

    def one_reach() -> None:
        for _ in range(env.n_steps):
            env.step(actions[k[0] & 4095])
            k[0] += 1
        env.reset()

    return rate(one_reach, env.n_steps, seconds)


def main() -> None:
    """Run the benchmark and print its table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="minimum timing window per figure")
    args = ap.parse_args()
    p = ArmParams()
    rng = np.random.default_rng(0)
    n_threads = numba.config.NUMBA_NUM_THREADS
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numba {numba.__version__} ({n_threads} threads), numpy {np.__version__}")

    env_rate = bench_env(args.seconds)
    print(f"\nArmReachEnv.step (n_sub=20, one core): {env_rate:,.0f} steps/s  (target >= 20,000)")

    print("\nbatched control step (n_sub=20), arm-steps/s")
    print(f"{'N':>6} {'numpy ref':>14} {'numba 1 thread':>16} {'numba ' + str(n_threads) + ' threads':>18}"
          f" {'1-thread / ref':>15} {'all / ref':>10}")
    for n in (1, 64, 1024):
        x = rest_state(np.radians(rng.uniform(20, 90, (n, 2))))
        u = rng.uniform(0, 1, (n, 6))
        out = np.empty_like(x)
        ref = rate(lambda: step_reference(p, x, u, 20), n, args.seconds)
        one = rate(lambda: step(p, x, u, out=out, parallel=False), n, args.seconds)
        allt = rate(lambda: step(p, x, u, out=out, parallel=True), n, args.seconds)
        print(f"{n:>6} {ref:>14,.0f} {one:>16,.0f} {allt:>18,.0f} {one / ref:>15.1f} {allt / ref:>10.1f}")
    print("\ntarget: >= 1,000,000 arm-steps/s at N = 1024 (both cores allowed)")


if __name__ == "__main__":
    main()
