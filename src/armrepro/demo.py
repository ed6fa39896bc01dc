"""A short demonstration of the arm and the reach task: random-excitation reaches as a table.

``python -m armrepro.demo [--reaches 8] [--seed 0] [--strength 1.0] [--level 0.5]``

Each reach starts where the previous one ended (as in training); excitations are drawn uniformly
in [0, level] every 20 ms. An untrained "controller" like this rarely acquires a target: the
table shows what the learning algorithms start from.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pandas as pd

from armrepro.task import ArmReachEnv


def random_reaches(n_reaches: int, seed: int, strength: float, level: float) -> pd.DataFrame:
    """Run random-excitation reaches; one row per reach (distances in cm, times in s)."""
    env = ArmReachEnv(strength=strength)
    rng = np.random.default_rng(seed)
    rows = []
    env.reset(seed=seed)
    for k in range(n_reaches):
        if k:
            env.reset()
        start_q = env.state[:2]
        d0 = np.linalg.norm(env.hand_position - env.goal_position)
        d_min, peak, total_reward, done = d0, 0.0, 0.0, False
        prev = env.hand_position
        while not done:
            _, r, term, trunc, info = env.step(rng.uniform(0.0, level, 6))
            hand = env.hand_position
            peak = max(peak, float(np.linalg.norm(hand - prev)) / env.params.dt)
            prev = hand
            d_min = min(d_min, float(np.linalg.norm(hand - env.goal_position)))
            total_reward += r
            done = term or trunc
        rows.append({
            "reach": k,
            "start q1,q2 [deg]": f"{math.degrees(start_q[0]):5.1f},{math.degrees(start_q[1]):5.1f}",
            "target q1,q2 [deg]": f"{math.degrees(env.goal[0]):5.1f},{math.degrees(env.goal[1]):5.1f}",
            "start dist [cm]": 100 * d0,
            "closest [cm]": 100 * d_min,
            "end dist [cm]": 100 * float(np.linalg.norm(env.hand_position - env.goal_position)),
            "peak speed [m/s]": peak,
            "return": total_reward,
            "success": bool(info["is_success"]),
            "time to target [s]": info["time_to_target"],
        })
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reaches", type=int, default=8, help="number of reaches (default 8)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--strength", type=float, default=1.0, help="muscle strength factor (paper: 1.0, 0.5)")
    ap.add_argument("--level", type=float, default=0.5, help="maximum random excitation in [0, 1]")
    args = ap.parse_args(argv)
    if args.reaches < 1:
        ap.error("--reaches must be at least 1")
    if not 0.0 <= args.level <= 1.0:
        ap.error("--level must lie in [0, 1]")
    df = random_reaches(args.reaches, args.seed, args.strength, args.level)
    print(f"Random-excitation reaches, strength {args.strength}, target radius 7.5 cm, timeout 1 s")
    print(df.to_markdown(index=False, floatfmt=".2f"))
    print(f"\nsuccess {df['success'].mean():.2f} ({df['success'].sum()}/{len(df)})")


if __name__ == "__main__":
    main()
