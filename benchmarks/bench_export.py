"""Single-observation inference latency of an exported actor: onnxruntime vs torch ``predict``, same run.

    python benchmarks/bench_export.py [RUN_DIR] [--n 5000]

Without RUN_DIR a smoke DDPG-HER controller is trained in a temp dir (seconds). The actor is
exported with :func:`armrepro.controllers.export.export_actor`, then both back ends answer the same ``n``
random observations one at a time, on one core (onnxruntime
``intra_op_num_threads=1``, ``torch.set_num_threads(1)``). Prints the median and p99 latency [µs]
and their share of the 20 ms control period of the 50 Hz FES controller (paper §IV.D).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def smoke_run(root: Path) -> Path:
    """Train a smoke DDPG-HER controller under ``root``; return its run directory."""
    from armrepro.config import compose_config
    from armrepro.runs import layout
    from armrepro.runs.driver import train_run
    from armrepro.runs.identity import run_key

    cfg = compose_config(["profile=smoke", f"out_root={root}", "algo=ddpg", "her=true"])
    run_dir = layout.run_dir(root, run_key(cfg))
    train_run(cfg, run_dir)
    return run_dir


def latencies(fn: Callable[[int], object], n: int, warmup: int = 200) -> np.ndarray:
    """Wall time of each of ``n`` calls ``fn(i)`` [s], after ``warmup`` untimed calls."""
    for i in range(warmup):
        fn(i)
    out = np.empty(n)
    clock = time.perf_counter
    for i in range(n):
        t0 = clock()
        fn(i)
        out[i] = clock() - t0
    return out


def main() -> None:
    """Run the benchmark and print its table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", nargs="?", type=Path, default=None,
                    help="a finished run (default: train a smoke run in a temp dir)")
    ap.add_argument("--n", type=int, default=5000, help="timed single-observation calls per back end")
    args = ap.parse_args()

    import onnxruntime
    import torch

    from armrepro.controllers.export import OnnxActor, export_actor, flatten_observation, random_observations
    from armrepro.runs import load_controller

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = args.run_dir if args.run_dir is not None else smoke_run(Path(tmp) / "runs")
        res = export_actor(run_dir, Path(tmp) / "actor.onnx")
        actor = OnnxActor(res.onnx_path, threads=1)
        model = load_controller(run_dir)
        obs = random_observations(model.observation_space, args.n, np.random.default_rng(0))
        singles = [{k: v[i] for k, v in obs.items()} for i in range(args.n)]
        flat = flatten_observation(obs, actor.segments)
        rows1 = [flat[i:i + 1] for i in range(args.n)]
        sess, name = actor.session, "obs"

        results = {
            "onnxruntime session.run, flat [1, 8]": latencies(
                lambda i: sess.run(None, {name: rows1[i]}), args.n),
            "onnxruntime OnnxActor(obs dict)": latencies(lambda i: actor(singles[i]), args.n),
            "torch model.predict(obs dict, deterministic)": latencies(
                lambda i: model.predict(singles[i], deterministic=True), args.n),
        }
        period = 0.020
        size_kib = res.onnx_path.stat().st_size / 1024
        print(f"actor of {run_dir} ({res.sidecar['run']['condition']}, obs clip "
              f"{res.sidecar['preprocessing']['obs_clip']}), {size_kib:.1f} KiB ONNX")
        print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, python "
              f"{sys.version.split()[0]}, onnxruntime {onnxruntime.__version__} (intra_op_num_threads=1), "
              f"torch {torch.__version__} (1 thread); {args.n} single-observation calls each")
        print(f"{'back end':46s} {'median [us]':>12s} {'p99 [us]':>10s} {'p99 / 20 ms':>12s}")
        for label, lat in results.items():
            med, p99 = np.percentile(lat, [50, 99]) * 1e6
            print(f"{label:46s} {med:12.1f} {p99:10.1f} {p99 * 1e-6 / period:12.2e}")
        ort_med = np.median(results["onnxruntime session.run, flat [1, 8]"])
        th_med = np.median(results["torch model.predict(obs dict, deterministic)"])
        print(f"torch predict / onnxruntime median: {th_med / ort_med:.1f}x; control period 20 ms = "
              f"{period / ort_med:.0f}x the onnxruntime median")


if __name__ == "__main__":
    main()
