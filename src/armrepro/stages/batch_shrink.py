"""``runs.evaluation.run_reaches_batch`` (one env per target radius, in lockstep) for K seeds at once.

Seed k's table is exactly ``run_reaches_batch(predict_k, [ArmReachEnv(**kw) for kw in env_kwargs],
n_reaches, seeds[k])``: per radius one :class:`armrepro.batched.envs.BatchedArmEnv` of K arms; every
reach starts on all radii together and lasts until each of them has ended, and at every step seed
k's actor sees the observations of its still-running radii as one matrix, in radius order, as SB3's
``predict`` does on the per-run path (so the actions are bit-identical, :class:`ExactActors`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from armrepro.batched.envs import BatchedArmEnv, StepOut
from armrepro.stages.batch_eval import ExactActors


def _step_some(env: BatchedArmEnv, u: np.ndarray, running: np.ndarray) -> StepOut:
    """Step only the arms where ``running`` is true; the others keep their state (arm, clock, flags)."""
    idle = np.flatnonzero(~running)
    kept = env.x[idle].copy()
    out = env.step(u)
    if idle.size:
        env.x[idle] = kept
        env.t[idle] -= 1
        for k in idle:
            env.flags[k].pop()
    return out


def run_reaches_radii(actors: ExactActors, env_kwargs: Sequence[dict[str, Any]], n_reaches: int,
                      seeds: Sequence[int], start_states: np.ndarray | None = None) -> list[pd.DataFrame]:
    """One ``run_reaches_batch`` table per seed (rows: reach, then radius; ``env`` = radius index).

    ``start_states`` (K, 10): where each seed's first reach starts (None: the seeded rest posture).
    """
    K, R = len(seeds), len(env_kwargs)
    if n_reaches < 1 or R == 0:
        raise ValueError("need n_reaches >= 1 and at least one env")
    if actors.n_seeds != K:
        raise ValueError(f"{actors.n_seeds} actors for {K} seeds")
    envs = [BatchedArmEnv(K, kw) for kw in env_kwargs]
    radii = [e.task.target_radius for e in envs]
    rows: list[list[dict[str, Any]]] = [[] for _ in range(K)]
    every = np.ones(K, dtype=bool)
    for reach in range(n_reaches):
        obs = [e.reset(seeds) if reach == 0 else e.reset_seeds(every) for e in envs]
        if reach == 0 and start_states is not None:
            obs = [e.set_states(start_states) for e in envs]
        start = [e.x[:, :2].copy() for e in envs]
        total = np.zeros((R, K))
        steps = np.zeros((R, K), dtype=np.int64)
        success = np.zeros((R, K), dtype=bool)
        ttt = np.full((R, K), np.nan)
        running = np.ones((R, K), dtype=bool)
        while running.any():
            u = np.zeros((R, K, 6))
            for k in np.flatnonzero(running.any(axis=0)):
                idx = np.flatnonzero(running[:, k])
                a = actors.seed_actions(int(k), np.stack([obs[i][k] for i in idx]))
                u[idx, k] = np.clip(np.asarray(a, dtype=np.float64).reshape(len(idx), 6), 0.0, 1.0)
            for i, e in enumerate(envs):
                if not running[i].any():
                    continue
                out = _step_some(e, u[i], running[i])
                obs[i] = out.obs
                live = running[i]
                total[i, live] += out.reward[live]
                steps[i, live] += 1
                ended = live & (out.terminated | out.truncated)
                success[i, ended], ttt[i, ended] = out.success[ended], out.time_to_target[ended]
                running[i, ended] = False
        for k in range(K):
            for i in range(R):
                rows[k].append({
                    "env": i, "reach": reach, "success": bool(success[i, k]),
                    "time_to_target": float(ttt[i, k]), "return": float(total[i, k]), "n_steps": int(steps[i, k]),
                    "start_q1": start[i][k, 0], "start_q2": start[i][k, 1], "radius": radii[i],
                })
    return [pd.DataFrame(r) for r in rows]


__all__ = ["run_reaches_radii"]
