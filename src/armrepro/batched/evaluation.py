"""``armrepro.runs.evaluation.run_reaches`` for K controllers at once (one batched actor call per step).

Seed k's evaluation is exactly ``run_reaches(policy_k, ArmReachEnv(**env_kwargs), n_reaches,
seeds[k], log=writers[k])``: the env is hard-reset with ``seeds[k]`` for the first reach and every
later reach starts where the previous one ended; the rows (and the MCAP log calls) are the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from armrepro.batched.envs import BatchedArmEnv

#: flat observations (K, 8) float32 -> env actions (K, 6)
BatchPolicy = Callable[[np.ndarray], np.ndarray]


def _log_step(log: Any, env: BatchedArmEnv, k: int, reach: int, step: int, u: np.ndarray,
              in_target: bool, hand: np.ndarray) -> None:
    x = env.x[k]
    log.add_step(reach=reach, step=step, t=step * env.dt, q=x[:2].copy(), dq=x[2:4].copy(), excitation=u,
                 activation=x[4:].copy(), hand=hand, target_q=env.goal[k].astype(np.float64),
                 target_xy=env.goal_xy[k].copy(), radius=env.task.target_radius, in_target=in_target)


def run_reaches_batched(policy: BatchPolicy, env_kwargs: dict[str, Any], n_reaches: int, seeds: Sequence[int],
                        logs: Sequence[Any | None] | None = None,
                        start_states: np.ndarray | None = None) -> list[pd.DataFrame]:
    """One ``run_reaches`` table per seed (see the module docstring); ``start_states`` (K, 10) as its ``start_state``."""
    if n_reaches < 1:
        raise ValueError(f"n_reaches must be >= 1, got {n_reaches}")
    K = len(seeds)
    logs = list(logs) if logs is not None else [None] * K
    env = BatchedArmEnv(K, env_kwargs)
    obs = env.reset(seeds)
    if start_states is not None:
        obs = env.set_states(start_states)
    radius = env.task.target_radius
    rows: list[list[dict[str, Any]]] = [[] for _ in range(K)]
    reach = np.zeros(K, dtype=np.int64)
    total = np.zeros(K)
    steps = np.zeros(K, dtype=np.int64)
    start_q = env.x[:, :2].copy()
    target_q = env.goal.astype(np.float64)
    target_xy = env.goal_xy.copy()

    def begin(k: int) -> None:
        start_q[k], target_q[k], target_xy[k] = env.x[k, :2], env.goal[k], env.goal_xy[k]
        if logs[k] is not None:
            _log_step(logs[k], env, k, int(reach[k]), 0, np.zeros(6), bool(env.flags[k][0]),
                      np.array(env.task.hand(env.x[k, 0], env.x[k, 1])))

    for k in range(K):
        begin(k)
    while np.any(reach < n_reaches):
        u = np.clip(np.asarray(policy(obs), dtype=np.float64).reshape(K, 6), 0.0, 1.0)
        out = env.step(u)
        total += out.reward
        steps += 1
        ended = out.terminated | out.truncated
        for k in range(K):
            if reach[k] >= n_reaches:
                continue
            if logs[k] is not None:
                _log_step(logs[k], env, k, int(reach[k]), int(steps[k]), u[k], bool(out.in_target[k]),
                          np.array(env.task.hand(env.x[k, 0], env.x[k, 1])))
            if not ended[k]:
                continue
            ttt = float(out.time_to_target[k])
            if logs[k] is not None:
                logs[k].end_reach(reach=int(reach[k]), success=bool(out.success[k]),
                                  time_to_target=None if math.isnan(ttt) else ttt, start_q=start_q[k].copy(),
                                  target_q=target_q[k].copy(), target_xy=target_xy[k].copy(), radius=radius,
                                  n_steps=int(steps[k]))
            n = int(steps[k])
            rows[k].append({
                "reach": int(reach[k]), "success": bool(out.success[k]), "time_to_target": ttt,
                "return": float(total[k]), "n_steps": n, "duration": n * env.dt,
                "start_q1": start_q[k, 0], "start_q2": start_q[k, 1],
                "target_q1": target_q[k, 0], "target_q2": target_q[k, 1],
                "target_x": target_xy[k, 0], "target_y": target_xy[k, 1], "radius": radius,
            })
        if np.any(ended):
            obs = env.reset_seeds(ended)
            for k in np.flatnonzero(ended):
                if reach[k] < n_reaches:
                    reach[k] += 1
                    total[k], steps[k] = 0.0, 0
                    if reach[k] < n_reaches:
                        begin(int(k))
        else:
            obs = out.obs
    return [pd.DataFrame(r) for r in rows]


__all__ = ["BatchPolicy", "run_reaches_batched"]
