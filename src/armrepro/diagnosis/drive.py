"""Drive a run's final actor, with training's uniform random exploration, on the arm under each joint-stop model.

The reaches are those of training: a new uniform target per 1 s reach, the arm starting where the last one ended
(from the training arm's final state), a ``algo.random_exploration`` share of steps replaced by U(0, 1)
excitations. What is compared is what HER would relabel with: the achieved goals of those reaches.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from armrepro.diagnosis import numerics as nm
from armrepro.diagnosis.rundata import RunData

STOP_MODELS = ("rigid", "clamp")
CELL_DEG = 5.0  # grid of the goal-box coverage [deg]


def _env(run: RunData, joint_stops: str) -> Any:
    from armrepro.config import env_kwargs
    from armrepro.task import ArmReachEnv

    cfg = replace(run.cfg, arm=replace(run.cfg.arm, joint_stops=joint_stops))
    return ArmReachEnv(**env_kwargs(cfg))


def rollout(run: RunData, joint_stops: str, n_reaches: int, seed: int) -> dict[str, np.ndarray]:
    """(n_reaches, T, 2) next achieved goals [rad], goals [rad], commands (n, T, 6) [0, 1], successes (n,)."""
    env = _env(run, joint_stops)
    rng = np.random.default_rng(seed)
    p_random = float(run.cfg.algo.random_exploration)
    obs, _ = env.reset(seed=seed)
    env.reset(options={"state": run.arm_state})  # the training arm's final state, a fresh target
    obs = env._obs()  # noqa: SLF001  the observation of that state (reset returned the seeded posture's)
    ags, goals, cmds, ok = [], [], [], []
    for _ in range(n_reaches):
        ag_r, cmd_r = [], []
        goals.append(obs["desired_goal"].copy())
        done = False
        while not done:
            flat = np.concatenate([obs[k] for k in ("achieved_goal", "desired_goal", "observation")])[None]
            a = nm.excitation(np.tanh(nm.pre_tanh(run.nets, flat).astype(np.float64)))[0]
            if rng.random() < p_random:
                a = rng.uniform(0.0, 1.0, size=a.shape)
            obs, _, term, trunc, info = env.step(a.astype(np.float32))
            ag_r.append(obs["achieved_goal"].copy())
            cmd_r.append(a)
            done = term or trunc
        ok.append(bool(info.get("is_success", False)))
        ags.append(ag_r)
        cmds.append(cmd_r)
        obs, _ = env.reset()
    return {"achieved": np.asarray(ags, dtype=np.float64), "goal": np.asarray(goals, dtype=np.float64),
            "cmd": np.asarray(cmds), "success": np.asarray(ok)}


def motion_metrics(run: RunData, roll: dict[str, np.ndarray]) -> dict[str, float]:
    """Hand motion and HER's material in the reaches of :func:`rollout`."""
    from armrepro.arm import endpoint
    from armrepro.config import arm_params

    p = arm_params(run.cfg)
    radius = float(run.cfg.env.target_radius)
    low, high = float(run.cfg.env.goal_low), float(run.cfg.env.goal_high)

    def inside(ag: np.ndarray, g: np.ndarray) -> np.ndarray:
        return np.linalg.norm(endpoint(p, ag) - endpoint(p, g), axis=-1) < radius

    ag = roll["achieved"]
    hand = endpoint(p, ag)
    shares = [nm.relabel_inside_share(e, inside)[0] for e in ag]
    exc = np.array([nm.excursion(h) for h in hand])
    flat = ag.reshape(-1, 2)
    box = nm.in_box(flat, low, high)
    cells = {tuple(c) for c in np.floor(np.degrees(flat[box]) / CELL_DEG).astype(int)}
    n_cells = int(np.ceil(np.degrees(high - low) / CELL_DEG)) ** 2
    q_lo, q_hi = np.asarray(run.cfg.arm.q_min), np.asarray(run.cfg.arm.q_max)
    tol = np.radians(1.0)
    on_stop = np.any((flat <= q_lo + tol) | (flat >= q_hi - tol), axis=1)
    deg = np.degrees(flat)
    return {
        "hand_path_median_m": float(np.median([nm.path_length(h) for h in hand])),
        "hand_excursion_median_m": float(np.median(exc)),
        "episodes_within_radius_share": float(np.mean(exc < radius)),
        "relabel_inside_share": float(np.mean(shares)),
        "achieved_in_goal_box_share": float(box.mean()),
        "goal_box_cells_visited_share": len(cells) / n_cells,
        "real_success_share": float(roll["success"].mean()),
        "on_a_stop_share": float(on_stop.mean()),
        "q1_median_deg": float(np.median(deg[:, 0])), "q2_median_deg": float(np.median(deg[:, 1])),
    }


def compare_stops(run: RunData, n_reaches: int = 100, seed: int = 0) -> dict[str, Any]:
    """``drive_<stops>_<metric>`` for each of :data:`STOP_MODELS`: the same actor, exploration and targets."""
    out: dict[str, Any] = {}
    for stops in STOP_MODELS:
        m = motion_metrics(run, rollout(run, stops, n_reaches, seed))
        out |= {f"drive_{stops}_{k}": v for k, v in m.items()}
    return out


__all__ = ["CELL_DEG", "STOP_MODELS", "compare_stops", "motion_metrics", "rollout"]
