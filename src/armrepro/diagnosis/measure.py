"""One run's diagnosis row: saturation, pre-tanh, critic gradients, relabelled rewards, hand motion (stored window)."""

from __future__ import annotations

from typing import Any

import numpy as np

from armrepro.diagnosis import numerics as nm
from armrepro.diagnosis.rundata import RunData

AG, DG = slice(0, 2), slice(2, 4)  # achieved / desired goal columns of a flat observation
#: an episode counts as "stuck" when at least this share of its steps have every command saturated; a
#: fully saturated policy with 30 % uniform random steps gives 0.7, the random steps alone 1e-6
STUCK_EPISODE_SHARE = 0.5


def _inside_fn(run: RunData) -> nm.InsideFn:
    from armrepro.arm import endpoint
    from armrepro.config import arm_params

    p = arm_params(run.cfg)
    radius = float(run.cfg.env.target_radius)

    def inside(achieved: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return np.linalg.norm(endpoint(p, achieved) - endpoint(p, goal), axis=-1) < radius

    return inside


def _hand(run: RunData, q: np.ndarray) -> np.ndarray:
    from armrepro.arm import endpoint
    from armrepro.config import arm_params

    return endpoint(arm_params(run.cfg), q)


def relabelled_obs(run: RunData, rng: np.random.Generator) -> np.ndarray:
    """The stored observations with one HER ``future`` goal each (SB2 rule), as the virtual rows of a batch."""
    obs = run.obs.copy()
    for e in run.episodes:
        T = len(e)
        for t, row in enumerate(e):
            lo, hi = nm.future_goal_range(t, T)
            obs[row, DG] = run.next_obs[e[rng.integers(lo, hi)], AG]
    return obs


def curve_onset(run: RunData) -> dict[str, Any]:
    """Saturation over training from the learning curve: evaluations whose mean return is that of commands exactly
    on the bounds with the hand never inside (:func:`armrepro.diagnosis.numerics.bounds_pattern`)."""
    c = run.curve
    env = run.cfg.env
    n_steps = int(round(float(env.timeout) / float(run.cfg.arm.dt)))
    ks = [nm.bounds_pattern(float(r), n_steps, float(env.step_reward), float(env.activation_weight))
          for r in c["mean_return"]]
    flags = [k is not None for k in ks]
    steps = c["step"].to_numpy()
    first, stuck = nm.first_true(flags), nm.sustained_onset(flags)
    last = int(np.flatnonzero(flags)[-1]) if any(flags) else None
    return {
        "evals_on_bounds": int(sum(flags)), "n_evals": len(flags),
        "first_on_bounds_step": None if first is None else int(steps[first]),
        "on_bounds_from_step": None if stuck is None else int(steps[stuck]),
        "left_bounds_step": None if last is None or last == len(flags) - 1 else int(steps[last + 1]),
        "final_bounds_k": ks[-1],
        "bounds_k_series": " ".join("-" if k is None else str(k) for k in ks),
    }


def window_saturation(run: RunData) -> tuple[dict[str, Any], np.ndarray]:
    """Saturation of the stored actions (policy and random steps together) and per episode its all-saturated share."""
    p_random = float(run.cfg.algo.random_exploration)
    chance, chance_all = nm.chance_saturation(run.act.shape[1])
    sat = nm.saturated(run.act)
    all_sat = sat.all(axis=1)
    per_ep = np.array([all_sat[e].mean() for e in run.episodes])
    onset = nm.sustained_onset(per_ep >= STUCK_EPISODE_SHARE)
    share = float(sat.mean())
    row = {
        "window_first_step": run.first_step, "window_steps": len(run.act), "window_episodes": len(run.episodes),
        "buffer_sat_share": share, "buffer_all_sat_share": float(all_sat.mean()),
        "policy_sat_share": float(np.clip(nm.policy_share(share, p_random, chance), 0.0, 1.0)),
        "policy_all_sat_share": float(np.clip(nm.policy_share(float(all_sat.mean()), p_random, chance_all), 0.0, 1.0)),
        "chance_sat_share": chance, "chance_all_sat_share": chance_all,
        "stuck_episode_share": float(np.mean(per_ep >= STUCK_EPISODE_SHARE)) if len(per_ep) else np.nan,
        "window_stuck_from_step": None if onset is None else int(run.first_step + run.episodes[onset][0]),
        "window_stuck_censored": onset == 0,
    }
    return row, per_ep


def gradients(run: RunData, obs: np.ndarray, tag: str) -> dict[str, Any]:
    """Pre-tanh, critic action gradient and the tanh-passed gradient of the final networks at ``obs``."""
    u = nm.pre_tanh(run.nets, obs)
    a = np.tanh(u.astype(np.float64)).astype(np.float32)
    sat = nm.saturated(a)
    _, dq = nm.q_and_action_grad(run.nets, obs, a)
    f32 = nm.tanh_grad_factor(u, np.float32)
    passed32 = np.abs(dq * f32)
    log_passed = np.log10(np.maximum(np.abs(dq.astype(np.float64)), 1e-300)) + nm.log10_tanh_grad(u)
    absu = np.abs(u)
    row = {
        "actor_sat_share": float(sat.mean()),
        "pre_tanh_abs_median": float(np.median(absu)),
        "pre_tanh_abs_p10": float(np.percentile(absu, 10)),
        "pre_tanh_abs_max": float(absu.max()),
        "zero_grad_share": float(np.mean(f32 == 0.0)),  # components whose float32 tanh gradient is exactly 0
        "muscles_zero_grad_everywhere": int(np.sum(np.all(f32 == 0.0, axis=0))),
        "dq_da_abs_median_at_bounds": float(np.median(np.abs(dq[sat]))) if sat.any() else np.nan,
        "dq_da_inward_share_at_bounds": float(np.mean(nm.inward(a, dq)[sat])) if sat.any() else np.nan,
        "passed_grad_median_f32": float(np.median(passed32)),
        "tanh_factor_log10_median": float(np.median(nm.log10_tanh_grad(u))),  # exact, not rounded to float32
        "passed_grad_log10_median_exact": float(np.median(log_passed)),
        "actor_out_grad_norm": nm.actor_output_grad_norm(run.nets, obs),
    }
    return {f"{tag}_{k}": v for k, v in row.items()}


def relabelling(run: RunData) -> dict[str, Any]:
    """Exact shares of the stored episodes' HER relabels that are rewarded as inside, and the real rewards."""
    inside = _inside_fn(run)
    env = run.cfg.env
    shares = [nm.relabel_inside_share(run.next_obs[e, AG], inside)[0] for e in run.episodes]
    real_inside = inside(run.next_obs[:, AG], run.obs[:, DG])
    penalty = 0.0  # her.relabel_penalty=false: relabelled rows carry no activation penalty (SB2 2.10.0)
    if run.cfg.her.relabel_penalty:
        penalty = float(np.mean(-float(env.activation_weight) * np.linalg.norm(nm.excitation(run.act), axis=1)))
    share = float(np.mean(shares)) if shares else np.nan
    goals_in_box = nm.in_box(run.next_obs[:, AG], float(env.goal_low), float(env.goal_high))
    return {
        "relabel_inside_share": share,
        "relabel_reward_mean": nm.relabel_reward(share, float(env.step_reward), float(env.target_reward), penalty),
        "real_inside_share": float(real_inside.mean()),
        "real_reward_mean": float(run.rew.mean()),
        "achieved_in_goal_box_share": float(goals_in_box.mean()),
    }


def hand_motion(run: RunData) -> dict[str, Any]:
    """Hand path per stored episode and where the arm is [deg]."""
    q = run.next_obs[:, AG].astype(np.float64)
    hand = _hand(run, q)
    paths = [nm.path_length(hand[e]) for e in run.episodes]
    exc = [nm.excursion(hand[e]) for e in run.episodes]
    radius = float(run.cfg.env.target_radius)
    deg = np.degrees(q)
    return {
        "hand_path_median_m": float(np.median(paths)), "hand_excursion_median_m": float(np.median(exc)),
        "episodes_within_radius_share": float(np.mean(np.asarray(exc) < radius)),
        "q1_median_deg": float(np.median(deg[:, 0])), "q2_median_deg": float(np.median(deg[:, 1])),
        "on_a_stop_share": float(np.mean(_on_stop(run, q))),
    }


def _on_stop(run: RunData, q: np.ndarray, tol: float = np.radians(1.0)) -> np.ndarray:
    lo, hi = np.asarray(run.cfg.arm.q_min), np.asarray(run.cfg.arm.q_max)
    return np.any((q <= lo + tol) | (q >= hi - tol), axis=1)


def final_pattern(run: RunData) -> str:
    """The final actor's mean excitation per muscle on the stored observations, e.g. ``0.00 0.00 1.00 ...``."""
    u = nm.pre_tanh(run.nets, run.obs)
    return " ".join(f"{v:.2f}" for v in nm.excitation(np.tanh(u.astype(np.float64))).mean(axis=0))


def measure(run: RunData, seed: int = 0) -> tuple[dict[str, Any], np.ndarray]:
    """The run's diagnosis row and its per-episode all-saturated share over the stored window."""
    row: dict[str, Any] = {"run": str(run.run_dir), "backend": run.backend, "seed": run.seed,
                           "strength": float(run.cfg.strength), "joint_stops": str(run.cfg.arm.joint_stops),
                           "trained": run.trained, "final_success": run.final_success}
    row |= curve_onset(run)
    sat, per_ep = window_saturation(run)
    row |= sat
    row |= gradients(run, run.obs, "real")
    row |= gradients(run, relabelled_obs(run, np.random.default_rng(seed)), "relabelled")
    row |= relabelling(run)
    row |= hand_motion(run)
    row["mean_excitation"] = final_pattern(run)
    return row, per_ep


__all__ = ["STUCK_EPISODE_SHARE", "curve_onset", "gradients", "hand_motion", "measure", "relabelled_obs",
           "relabelling", "window_saturation"]
