"""SB3 backend vs batched backend, side by side in one run (one core each), and the matmul roof.

    python benchmarks/bench_backends.py [--sb3-steps 3000] [--batched-steps 1500] [--ks 8 32]

Every measurement runs in its own child process with one torch thread, one after the other, so
all figures of one invocation see the same machine (other load included: compare the ratios).

Printed:

* per condition (DDPG/TD3 x HER), the paper profile's settings: seed-steps/s of the SB3 backend
  (``build_model`` + ``learn``, one run) and of the batched backend at each K (``BatchedTrainer``,
  K seeds in one process), and the evaluation rate of both (``run_reaches`` with ``predict`` vs
  the batched evaluation), peak RSS;
* the projected wall time of the paper profile (8 conditions x 32 seeds x 100 000 steps, 8
  evaluations of 100 reaches per run) on 2 cores: SB3 one run per core, batched one condition
  (K = 32) per core -- and the ratio;
* the roof: the batched matrix products of one K = 32, batch-128 update (TD3 and DDPG), recorded
  with their exact shapes and strides and timed alone; the update's matmul FLOP/s over that roof
  is the fraction of the machine's own batched-matmul throughput the training arithmetic sustains.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from dataclasses import replace
from typing import Any

CONDITIONS = [("ddpg", "false"), ("ddpg", "true"), ("td3", "false"), ("td3", "true")]
PAPER_STEPS, PAPER_SEEDS, PAPER_STRENGTHS = 100_000, 32, 2
PAPER_EVALS, PAPER_EVAL_REACHES, REACH_STEPS = 8, 100, 50  # eval at 0, every 15 000 and at the end
CORES = 2


def _cfg(algo: str, her: str) -> Any:
    from armrepro.config import compose_config

    return compose_config(["profile=paper", f"algo={algo}", f"her={her}"])


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def child_sb3(algo: str, her: str, steps: int, eval_reaches: int) -> dict[str, float]:
    """One SB3-backend run: training and evaluation steps per second."""
    import torch

    from armrepro.config import env_kwargs
    from armrepro.rl.build import build_model, make_vec_env
    from armrepro.runs.evaluation import run_reaches
    from armrepro.task import ArmReachEnv

    cfg = _cfg(algo, her)
    model = build_model(cfg, make_vec_env(cfg), seed=0)
    torch.set_num_threads(1)
    model.learn(300)  # past warm-up and the first training phases
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    train = steps / (time.perf_counter() - t0)
    env = ArmReachEnv(**env_kwargs(cfg))
    t0 = time.perf_counter()
    run_reaches(lambda o: model.predict(o, deterministic=True)[0], env, eval_reaches, 1)
    ev = eval_reaches * REACH_STEPS / (time.perf_counter() - t0)
    return {"train": train, "eval": ev, "rss_mb": _rss_mb()}


def child_batched(algo: str, her: str, k: int, steps: int, eval_reaches: int) -> dict[str, float]:
    """K seeds in one batched process: seed-steps per second of training and of evaluation."""
    from armrepro.batched.trainer import BatchedTrainer

    cfg = _cfg(algo, her)
    tr = BatchedTrainer([replace(cfg, seed=s) for s in range(k)])
    tr.learn(300)
    t0 = time.perf_counter()
    tr.learn(300 + steps)
    train = k * steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    tr.evaluate(eval_reaches, list(range(k)))
    ev = k * eval_reaches * REACH_STEPS / (time.perf_counter() - t0)
    return {"train": train, "eval": ev, "rss_mb": _rss_mb(), "buffer_mb": tr.buffer.nbytes / 1e6}


def child_roof(algo: str, k: int, batch: int, reps: int) -> dict[str, float]:
    """One batched update: its time, its matmul FLOPs, and the same matmuls timed alone."""
    import torch as th
    from torch.utils._python_dispatch import TorchDispatchMode

    from armrepro.batched.nets import StackedPolicy, spec_from_config
    from armrepro.batched.update import BatchedLearner, update_conf_from_config

    th.set_num_threads(1)
    cfg = _cfg(algo, "true")
    pol = StackedPolicy(k, spec_from_config(cfg))
    pol.init_weights([th.Generator().manual_seed(s) for s in range(k)])
    learner = BatchedLearner(pol, update_conf_from_config(cfg))
    g = th.Generator().manual_seed(0)
    obs, nobs = th.randn(k, batch, 8, generator=g) * 3, th.randn(k, batch, 8, generator=g) * 3
    act = th.rand(k, batch, 6, generator=g) * 2 - 1
    rew, done = th.randn(k, batch, 1, generator=g), th.zeros(k, batch, 1)
    noise = th.randn(k, batch, 6, generator=g) * 0.2 if learner.conf.target_policy_noise > 0 else None
    n_cycle = max(1, learner.conf.policy_delay)  # one full cycle: critic updates + one actor update

    def cycle() -> None:
        for _ in range(n_cycle):
            learner.update(obs, act, nobs, rew, done, noise)

    ops = {th.ops.aten.bmm.default, th.ops.aten.baddbmm.default, th.ops.aten.mm.default, th.ops.aten.addmm.default}
    calls: list[tuple[Any, list[Any]]] = []

    class Record(TorchDispatchMode):
        def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:
            if func in ops:
                calls.append((func, [(a.shape, a.stride()) if isinstance(a, th.Tensor) else a for a in args]))
            return func(*args, **(kwargs or {}))

    for _ in range(5):
        cycle()
    with Record():
        cycle()
    flops = 0.0
    for func, args in calls:
        shapes = [a[0] for a in args if isinstance(a, tuple)]
        a_, b_ = shapes[-2], shapes[-1]
        batch_n = a_[0] if len(a_) == 3 else 1
        flops += 2.0 * batch_n * a_[-2] * a_[-1] * b_[-1]
    t0 = time.perf_counter()
    for _ in range(reps):
        cycle()
    t_update = (time.perf_counter() - t0) / reps
    tensors = [(func, [th.randn(a[0]).as_strided(a[0], a[1]) if isinstance(a, tuple) else a for a in args])
               for func, args in calls]
    for func, args in tensors:
        func(*args)
    t0 = time.perf_counter()
    for _ in range(reps):
        for func, args in tensors:
            func(*args)
    t_mm = (time.perf_counter() - t0) / reps
    # the largest single shape, alone: (K, B, 64) x (64, 64)
    x, w = th.randn(k, batch, 64), th.randn(k, 64, 64).transpose(1, 2)
    for _ in range(10):
        th.bmm(x, w)
    t0 = time.perf_counter()
    for _ in range(reps * 5):
        th.bmm(x, w)
    peak = 2.0 * k * batch * 64 * 64 / ((time.perf_counter() - t0) / (reps * 5))
    return {"t_update": t_update / n_cycle, "flops": flops / n_cycle, "t_mm": t_mm / n_cycle, "n_mm": len(calls),
            "peak_64x64": peak}


def _child(args: list[str]) -> dict[str, Any]:
    out = subprocess.run([sys.executable, __file__, "--child", json.dumps(args)], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    """Run every measurement in a child process and print the comparison."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sb3-steps", type=int, default=3000)
    ap.add_argument("--batched-steps", type=int, default=1500, help="steps per seed")
    ap.add_argument("--ks", type=int, nargs="+", default=[8, 32])
    ap.add_argument("--eval-reaches", type=int, default=10)
    ap.add_argument("--roof-reps", type=int, default=30)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        kind, *rest = json.loads(a.child)
        fn = {"sb3": child_sb3, "batched": child_batched, "roof": child_roof}[kind]
        print(json.dumps(fn(*rest)))
        return

    print(f"one core per measurement, 1 torch thread; SB3 {a.sb3_steps} steps, batched {a.batched_steps} "
          f"steps per seed; paper settings per condition")
    head = f"{'condition':<10} {'SB3 steps/s':>11} {'eval/s':>7} {'RSS MB':>7}"
    for k in a.ks:
        head += f" | {'K=' + str(k) + ' seed-steps/s':>19} {'x SB3':>6} {'eval/s':>7} {'RSS MB':>7}"
    print(head)
    res: dict[tuple[str, str], dict[str, Any]] = {}
    for algo, her in CONDITIONS:
        sb3 = _child(["sb3", algo, her, a.sb3_steps, a.eval_reaches])
        row = {"sb3": sb3}
        line = f"{algo.upper() + ('-HER' if her == 'true' else ''):<10} {sb3['train']:>11.0f} {sb3['eval']:>7.0f} " \
               f"{sb3['rss_mb']:>7.0f}"
        for k in a.ks:
            b = _child(["batched", algo, her, k, a.batched_steps, a.eval_reaches])
            row[k] = b
            line += f" | {b['train']:>19.0f} {b['train'] / sb3['train']:>6.2f} {b['eval']:>7.0f} {b['rss_mb']:>7.0f}"
        res[(algo, her)] = row
        print(line, flush=True)

    # paper profile projection: per condition, 32 seeds x (100 000 training steps + 8 x 100 reaches)
    eval_steps = PAPER_EVALS * PAPER_EVAL_REACHES * REACH_STEPS
    kmax = max(a.ks)
    sb3_cpu = sum(PAPER_SEEDS * (PAPER_STEPS / r["sb3"]["train"] + eval_steps / r["sb3"]["eval"])
                  for r in res.values()) * PAPER_STRENGTHS
    bat_cpu = sum(PAPER_SEEDS * (PAPER_STEPS / r[kmax]["train"] + eval_steps / r[kmax]["eval"])
                  for r in res.values()) * PAPER_STRENGTHS
    print(f"\npaper profile (8 conditions x 32 seeds x 100 000 steps + 8 evaluations of 100 reaches), {CORES} cores:")
    print(f"  SB3 backend, one run per core:          {sb3_cpu / CORES / 3600:6.2f} h")
    print(f"  batched backend, K={kmax}, one condition per core: {bat_cpu / CORES / 3600:6.2f} h   "
          f"speed-up {sb3_cpu / bat_cpu:.2f}x  (target: <= 2 h, >= 6x)")
    print("  (one process per core; scaling of two processes on two cores taken as 2x; measured ~1.9-1.95x on a 2-core machine)")

    print("\nroof: one K=32 update at batch 128, its batched matmuls alone")
    for algo in ("td3", "ddpg"):
        r = _child(["roof", algo, 32, 128, a.roof_reps])
        achieved, roof = r["flops"] / r["t_update"], r["flops"] / r["t_mm"]
        print(f"  {algo.upper():<5} update {r['t_update'] * 1e3:6.2f} ms = {32 / r['t_update']:5.0f} seed-updates/s, "
              f"{r['flops'] / 1e6:6.1f} MFLOP ({r['n_mm']} matmuls per cycle); achieved {achieved / 1e9:5.1f} GFLOP/s, "
              f"roof {roof / 1e9:5.1f} GFLOP/s (bmm 64x64 alone {r['peak_64x64'] / 1e9:5.1f}) -> "
              f"{achieved / roof:5.1%} of the roof (target >= 50 %)")


if __name__ == "__main__":
    main()
