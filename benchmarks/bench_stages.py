"""Evaluate and shrink-target on N runs: the batched stage path against the per-run path, same run.

    python benchmarks/bench_stages.py [--seeds 4] [--algos td3 ddpg] [--n-reaches 100] [--jobs 1]
    python benchmarks/bench_stages.py --outputs outputs --profile quick --backend sb3   # existing runs

Without ``--outputs``, smoke-profile runs (HER, strength 1.0, ``--seeds`` seeds per algorithm) are
trained in a temp dir first (seconds each; not timed). Both paths evaluate the same runs with the
stage functions (``evaluate_runs`` / ``shrink_runs``: input checks, MCAP logs, rows), into temp
dirs; the tables are checked equal. Also timed: the batched evaluate rollout of the largest group
with and without its MCAP logs (what log writing costs on the hot path). Prints wall seconds
[s], the per-run / batched ratio and the machine (CPU model, cores, load average).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def cpu_model() -> str:
    """The CPU model name (``/proc/cpuinfo``), else what ``platform`` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def train_runs(root: Path, algos: list[str], seeds: int) -> None:
    """Train smoke runs (HER, strength 1.0) of ``algos`` x ``seeds`` under ``root`` (sb3 backend)."""
    from armrepro.config import compose_config
    from armrepro.runs.driver import train_run

    for algo in algos:
        for s in range(seeds):
            train_run(compose_config(["profile=smoke", "backend=sb3", f"out_root={root}", f"algo={algo}", "her=true",
                                      "strength=1.0", f"seed={s}"]))


def write_study_plan(outputs: Path, profile: str, backend: str, overrides: list[str]) -> Path:
    """Write the plan of the runs :func:`train_runs` trained (what their sweep would write), which the stages read."""
    from armrepro.stages.common import grid_overrides
    from armrepro.study.expand import build_plan
    from armrepro.study.store import write_plan

    return write_plan(build_plan(profile, grid_overrides(outputs, profile, backend, overrides)))


def timed(fn: Any, *args: Any, **kw: Any) -> tuple[float, Any]:
    """(wall seconds [s], result) of one call."""
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return time.perf_counter() - t0, out


def log_cost(runs: list[Any], n_reaches: int, radius: float, tmp: Path) -> tuple[int, float, float]:
    """(K, rollout [s] without logs, with logs [s]) of the batched evaluate pass of the largest group."""
    from contextlib import ExitStack

    from armrepro.batched.evaluation import run_reaches_batched
    from armrepro.config import env_kwargs
    from armrepro.logs import ReachLogWriter
    from armrepro.runs.schedule import eval_seed
    from armrepro.stages.batch_eval import ExactActors, group_key, group_runs
    from armrepro.stages.inputs import load_checked_controller

    group = [runs[i] for i in max(group_runs(runs, lambda r: group_key(r, radius)), key=len)]
    cfg = group[0].config
    actors = ExactActors([load_checked_controller(r) for r in group], cfg)
    kw = env_kwargs(cfg, target_radius=radius)
    seeds = [eval_seed(r.config.seed) for r in group]
    bare, _ = timed(run_reaches_batched, actors, kw, n_reaches, seeds)
    with ExitStack() as stack:
        writers = [stack.enter_context(ReachLogWriter(tmp / f"log{k}.mcap")) for k in range(len(group))]
        t0 = time.perf_counter()
        run_reaches_batched(actors, kw, n_reaches, seeds, writers)
    logged = time.perf_counter() - t0  # closing (flush, fsync) included
    return len(group), bare, logged


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--outputs", help="an outputs root with finished runs (default: train smoke runs)")
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--backend", default="sb3", help="training backend of the runs under --outputs")
    ap.add_argument("--override", action="append", default=[], help="grid override (with --outputs)")
    ap.add_argument("--seeds", type=int, default=4, help="smoke seeds per algorithm to train")
    ap.add_argument("--algos", nargs="+", default=["td3", "ddpg"])
    ap.add_argument("--n-reaches", type=int, default=100)
    ap.add_argument("--radii", type=float, nargs="+", default=[0.075, 0.05, 0.025, 0.0125, 0.00625])
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args(argv)

    import pandas as pd

    from armrepro.publish import tables
    from armrepro.stages.common import select_runs
    from armrepro.stages.evaluate import evaluate_runs
    from armrepro.stages.shrink_target import shrink_runs

    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        if a.outputs is None:
            outputs, overrides = tmp / "outputs", ["her=true", "strength=1.0", f"algo={','.join(a.algos)}",
                                                  f"seed=range(0,{a.seeds})"]
            t_train, _ = timed(train_runs, outputs / "runs" / "smoke", a.algos, a.seeds)
            print(f"trained {len(a.algos) * a.seeds} smoke runs in {t_train:.0f} s (not part of the timings)")
            profile, backend = "smoke", "sb3"
            write_study_plan(outputs, profile, backend, overrides)
        else:
            outputs, overrides, profile, backend = Path(a.outputs), a.override, a.profile, a.backend
        runs = select_runs(profile, outputs, False, "bench", backend, overrides, keep_stale=True).runs
        radius = a.radii[0]
        res: dict[str, dict[str, float]] = {}
        tabs: dict[str, list[pd.DataFrame]] = {}
        for mode in ("per-run", "batched"):
            out = tmp / mode
            per_run = mode == "per-run"
            t_ev, (ev, _) = timed(evaluate_runs, "evaluate", runs, out, tables.EVAL_DIR, tables.EVAL_LOGS,
                                  a.n_reaches, radius, a.jobs, False, per_run)
            t_sh, (sh, _) = timed(shrink_runs, runs, a.n_reaches, tuple(a.radii), a.jobs, False, per_run)
            res[mode] = {"evaluate": t_ev, "shrink-target": t_sh}
            tabs[mode] = [pd.DataFrame([x for r in ev for x in r["reaches"]]),
                          pd.DataFrame([x for r in sh for x in r["reaches"]])]
        for b, r in zip(tabs["batched"], tabs["per-run"]):
            pd.testing.assert_frame_equal(b, r, check_exact=True)
        k, bare, logged = log_cost(runs, a.n_reaches, radius, tmp)

    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}; python {sys.version.split()[0]}, jobs {a.jobs}")
    print(f"{len(runs)} runs ({profile}, {backend}), {a.n_reaches} reaches per run"
          f" (shrink-target: x {len(a.radii)} radii); tables equal reach for reach: yes")
    print(f"{'stage':<15}{'per-run [s]':>13}{'batched [s]':>13}{'ratio':>8}")
    for stage in ("evaluate", "shrink-target"):
        p, b = res["per-run"][stage], res["batched"][stage]
        print(f"{stage:<15}{p:>13.2f}{b:>13.2f}{p / b:>7.1f}x")
    print(f"batched evaluate rollout of {k} seeds: {bare:.2f} s without logs, {logged:.2f} s with "
          f"(log writing {100 * (logged - bare) / logged:.0f} % of the pass)")


if __name__ == "__main__":
    main()
