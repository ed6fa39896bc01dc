"""Roll out a controller for N reaches by the paper's protocol and summarise the outcome.

Exploration is off (the caller passes a deterministic policy). The environment is hard-reset
with ``seed`` once, then every reach starts where the previous one ended, as in training. With
the same seed every evaluation of a run sees the same start posture and target sequence, so
the points of a learning curve differ only by the controller.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import pandas as pd

from armrepro.task import ArmReachEnv

Policy = Callable[[dict[str, np.ndarray]], np.ndarray]


def run_reaches(
    policy: Policy,
    env: ArmReachEnv,
    n_reaches: int,
    seed: int,
    log: Any | None = None,
    start_state: np.ndarray | None = None,
) -> pd.DataFrame:
    """Run ``n_reaches`` reaches; one row per reach (success, time to target [s], return, ...).

    ``start_state`` (10,), if given, is where the first reach starts instead of the seeded rest
    posture; the targets stay those of ``seed`` (the posture is still drawn, then replaced).

    ``log``, if given, is a :class:`armrepro.logs.ReachLogWriter` that receives every
    sample (step 0 = the start posture at t = 0, logged with excitation 0 since no command of
    this reach has acted yet, then steps 1..50) and every reach summary.
    """
    if n_reaches < 1:
        raise ValueError(f"n_reaches must be >= 1, got {n_reaches}")
    rows = []
    dt = env.params.dt
    for reach in range(n_reaches):
        # the first reach starts from a seeded rest posture, every later one where the last ended
        obs, info0 = env.reset(seed=seed, options={"hard": True}) if reach == 0 else env.reset()
        if reach == 0 and start_state is not None:  # same targets, other start: no draw ("goal" given)
            obs, info0 = env.reset(options={"state": start_state, "goal": env.goal.astype(np.float64)})
        start_q = env.state[:2]
        target_q, target_xy = env.goal.astype(np.float64), env.goal_position
        if log is not None:
            # the t = 0 sample (start posture) carries no command of this reach: excitation 0
            _log_step(log, env, reach, 0, np.zeros(6), bool(info0["in_target"]))
        total, k, done, info = 0.0, 0, False, {}
        while not done:
            u = np.clip(np.asarray(policy(obs), dtype=np.float64).reshape(6), 0.0, 1.0)
            obs, r, term, trunc, info = env.step(u)
            total += r
            k += 1
            if log is not None:
                _log_step(log, env, reach, k, u, bool(info["in_target"]))
            done = term or trunc
        ttt = info["time_to_target"]
        if log is not None:
            log.end_reach(reach=reach, success=bool(info["is_success"]),
                          time_to_target=None if math.isnan(ttt) else float(ttt), start_q=start_q,
                          target_q=target_q, target_xy=target_xy, radius=env.target_radius, n_steps=k)
        rows.append({
            "reach": reach,
            "success": bool(info["is_success"]),
            "time_to_target": ttt,
            "return": total,
            "n_steps": k,
            "duration": k * dt,
            "start_q1": start_q[0], "start_q2": start_q[1],
            "target_q1": target_q[0], "target_q2": target_q[1],
            "target_x": target_xy[0], "target_y": target_xy[1],
            "radius": env.target_radius,
        })
    return pd.DataFrame(rows)


def _log_step(log: Any, env: ArmReachEnv, reach: int, k: int, u: np.ndarray, in_target: bool) -> None:
    x = env.state
    log.add_step(reach=reach, step=k, t=k * env.params.dt, q=x[:2], dq=x[2:4], excitation=u,
                 activation=x[4:], hand=env.hand_position, target_q=env.goal.astype(np.float64),
                 target_xy=env.goal_position, radius=env.target_radius, in_target=in_target)


def summarize(reaches: pd.DataFrame) -> dict[str, float]:
    """Fraction success, time-to-target median and IQR over successful reaches [s], mean return."""
    ok = reaches.loc[reaches["success"], "time_to_target"].to_numpy(dtype=float)
    q25, q50, q75 = (np.percentile(ok, [25, 50, 75]) if ok.size else (math.nan,) * 3)
    return {
        "n_reaches": int(len(reaches)),
        "fraction_success": float(reaches["success"].mean()),
        "ttt_median": float(q50),
        "ttt_q25": float(q25),
        "ttt_q75": float(q75),
        "mean_return": float(reaches["return"].mean()),
    }


BatchPolicy = Callable[[dict[str, np.ndarray]], np.ndarray]


def run_reaches_batch(
    policy: BatchPolicy,
    envs: list[ArmReachEnv],
    n_reaches: int,
    seed: int,
    start_state: np.ndarray | None = None,
) -> pd.DataFrame:
    """:func:`run_reaches` for several envs in lockstep with one batched policy call per step.

    Every env is hard-reset with the same ``seed`` (so all see the same start posture and target
    sequence, e.g. one env per target radius; ``start_state`` as in :func:`run_reaches`). ``policy`` maps stacked observations (B, ...) to
    actions (B, 6). Rows carry an ``env`` column with the index into ``envs``.
    """
    if n_reaches < 1 or not envs:
        raise ValueError("need n_reaches >= 1 and at least one env")
    rows = []
    for reach in range(n_reaches):
        obs = [e.reset(seed=seed, options={"hard": True})[0] if reach == 0 else e.reset()[0] for e in envs]
        if reach == 0 and start_state is not None:  # as in run_reaches
            obs = [e.reset(options={"state": start_state, "goal": e.goal.astype(np.float64)})[0] for e in envs]
        start = [e.state[:2] for e in envs]
        totals = np.zeros(len(envs))
        steps = np.zeros(len(envs), dtype=int)
        infos: list[dict[str, Any]] = [{} for _ in envs]
        active = list(range(len(envs)))
        while active:
            batch = {k: np.stack([obs[i][k] for i in active]) for k in obs[active[0]]}
            actions = np.clip(np.asarray(policy(batch), dtype=np.float64).reshape(len(active), 6), 0.0, 1.0)
            still = []
            for j, i in enumerate(active):
                obs[i], r, term, trunc, infos[i] = envs[i].step(actions[j])
                totals[i] += r
                steps[i] += 1
                if not (term or trunc):
                    still.append(i)
            active = still
        for i, e in enumerate(envs):
            rows.append({
                "env": i, "reach": reach, "success": bool(infos[i]["is_success"]),
                "time_to_target": infos[i]["time_to_target"], "return": totals[i], "n_steps": int(steps[i]),
                "start_q1": start[i][0], "start_q2": start[i][1], "radius": e.target_radius,
            })
    return pd.DataFrame(rows)
