"""Training throughput of one run per condition (paper settings, one core) and its peak memory.

    python benchmarks/bench_train.py [--steps 10000] [--strength 1.0]

Each condition trains in its own child process (so peak RSS is that run's own) for ``--steps``
env steps with the paper profile's algorithm settings, one torch thread. Printed per condition:
env steps/s, the extrapolated time of a 100 000-step run, and peak RSS; the paper's figures
(§IV.D: about 6 min and 500 MB per TD3-HER run on an i7-4810MQ) and, as a baseline measured in the
same run, the bare environment (random excitations, no learning) are printed beside them.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

PAPER_MINUTES_PER_RUN = 6.0  # paper §IV.D
PAPER_RSS_MB = 500.0  # paper §IV.D (TD3-HER)
CONDITIONS = [("ddpg", "false"), ("ddpg", "true"), ("td3", "false"), ("td3", "true")]


def child(algo: str, her: str, steps: int, strength: float) -> None:
    """Train one model for ``steps`` steps and print a JSON line with its speed."""
    from armrepro.config import compose_config
    from armrepro.rl.build import build_model, make_vec_env

    cfg = compose_config(["profile=paper", f"algo={algo}", f"her={her}", f"strength={strength}"])
    model = build_model(cfg, make_vec_env(cfg), seed=0)
    t0 = time.perf_counter()
    model.learn(steps)
    dt = time.perf_counter() - t0
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"steps_per_s": model.num_timesteps / dt, "peak_rss_mb": rss_mb}))


def env_only(steps: int, strength: float) -> float:
    """Env steps/s with random excitations, no learning (the simulation's share of a run)."""
    import numpy as np

    from armrepro.task import ArmReachEnv

    env = ArmReachEnv(strength=strength)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(0, 1, 6))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    """Run every condition in a child process and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--strength", type=float, default=1.0)
    ap.add_argument("--child", nargs=2, metavar=("ALGO", "HER"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a.child[0], a.child[1], a.steps, a.strength)
        return
    paper_rate = 100_000 / (PAPER_MINUTES_PER_RUN * 60)
    print(f"{a.steps} training steps per condition, strength {a.strength}, 1 torch thread, one at a time")
    print(f"{'condition':<10} {'steps/s':>8} {'min/100k':>9} {'peak RSS MB':>12} {'vs paper speed':>15} "
          f"{'vs paper RSS':>13}")
    for algo, her in CONDITIONS:
        out = subprocess.run([sys.executable, __file__, "--steps", str(a.steps), "--strength", str(a.strength),
                              "--child", algo, her], capture_output=True, text=True, check=True)
        res = json.loads(out.stdout.strip().splitlines()[-1])
        rate, rss_mb = res["steps_per_s"], res["peak_rss_mb"]
        name = algo.upper() + ("-HER" if her == "true" else "")
        print(f"{name:<10} {rate:>8.0f} {100_000 / rate / 60:>9.1f} {rss_mb:>12.0f} "
              f"{rate / paper_rate:>14.2f}x {rss_mb / PAPER_RSS_MB:>12.2f}x")
    env_rate = env_only(a.steps, a.strength)
    print(f"{'env only':<10} {env_rate:>8.0f} {100_000 / env_rate / 60:>9.2f}  (baseline: simulation alone)")
    print(f"paper: {PAPER_MINUTES_PER_RUN:.0f} min per 100 000-step run ({paper_rate:.0f} steps/s), "
          f"{PAPER_RSS_MB:.0f} MB (TD3-HER), i7-4810MQ")


if __name__ == "__main__":
    main()
