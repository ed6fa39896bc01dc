"""The numbers of the DDPG-HER failure diagnosis on plain arrays: numpy only, no SB3, Gymnasium or torch.

Actions are in the policy's [-1, 1] scaling (what the replay buffer stores and the tanh outputs); an
excitation is ``(a + 1) / 2`` in [0, 1]. A command is *saturated* when its excitation is below 5 % or above
95 % (the behaviour stage's rule, :class:`armrepro.analysis.behaviour.BehaviourConf`), i.e. ``|a| > 0.9``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

SAT_LOW = 0.05  # excitation below this is saturated low [-] (paper §III.D "below 5 %")
SAT_HIGH = 0.95  # excitation above this is saturated high [-]
#: |pre-tanh| beyond which float32 tanh rounds to exactly +-1, so its gradient 1 - tanh^2 is exactly 0
TANH_F32_ZERO_GRAD = 13 * np.log(2.0)


def excitation(a: np.ndarray) -> np.ndarray:
    """Excitation [0, 1] of policy actions ``a`` in [-1, 1] (SB3's ``unscale_action`` for a [0, 1] box)."""
    return 0.5 * (np.asarray(a, dtype=np.float64) + 1.0)


def saturated(a: np.ndarray, low: float = SAT_LOW, high: float = SAT_HIGH) -> np.ndarray:
    """Per component: the excitation of action ``a`` ([-1, 1]) is below ``low`` or above ``high``."""
    e = excitation(a)
    return (e < low) | (e > high)


def chance_saturation(n_muscles: int = 6, low: float = SAT_LOW, high: float = SAT_HIGH) -> tuple[float, float]:
    """(share of saturated commands, share of steps with every command saturated) of uniform U(0, 1) excitations."""
    p = low + (1.0 - high)
    return p, p ** n_muscles


def buffer_share(policy_share: float, p_random: float, chance: float) -> float:
    """Share expected in the buffer when the policy's steps have ``policy_share`` and a ``p_random`` share
    of steps are uniform random (with ``chance``)."""
    return (1.0 - p_random) * policy_share + p_random * chance


def policy_share(buffer_value: float, p_random: float, chance: float) -> float:
    """Inverse of :func:`buffer_share`: the policy steps' share behind a buffer share (random steps removed)."""
    return (buffer_value - p_random * chance) / (1.0 - p_random)


def tanh_grad_factor(u: np.ndarray, dtype: type = np.float32) -> np.ndarray:
    """d tanh(u) / du = 1 - tanh(u)^2 computed in ``dtype`` as torch's tanh backward does (from the output, which
    is tanh correctly rounded to ``dtype``: exactly 0 in float32 beyond |u| = 13 ln 2 = 9.011)."""
    y = np.tanh(np.asarray(u, dtype=np.float64)).astype(dtype)
    return (np.asarray(1.0, dtype=dtype) - y * y).astype(dtype)


# --- networks ---------------------------------------------------------------------------------
Layer = tuple[np.ndarray, np.ndarray]  # (weight (out, in), bias (out,))


@dataclass(frozen=True)
class Nets:
    """One seed's actor and first critic as weight lists, and how they read their input."""

    actor: Sequence[Layer]  # obs -> hidden ... -> pre-tanh actions (ReLU between layers)
    critic: Sequence[Layer]  # Q net layers in order
    action_after_first_layer: bool  # SB2 DDPG critic layout: obs -> fc0 -> ReLU -> concat(action) -> ...
    obs_clip: float | None  # inputs clipped to [-clip, clip] (SB2 DDPG: 5)


def _clip(x: np.ndarray, clip: float | None) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    return x if clip is None else np.clip(x, -clip, clip)


def pre_tanh(nets: Nets, obs: np.ndarray) -> np.ndarray:
    """Actor pre-tanh outputs (B, 6) for flat observations (B, 8); the action is their tanh."""
    h = _clip(obs, nets.obs_clip)
    for i, (w, b) in enumerate(nets.actor):
        h = h @ w.T + b
        if i < len(nets.actor) - 1:
            h = np.maximum(h, 0.0)
    return h


def q_and_action_grad(nets: Nets, obs: np.ndarray, act: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Q (B,), dQ/da (B, 6)) of the first critic at flat observations (B, 8) and actions (B, 6) in [-1, 1]."""
    x = _clip(obs, nets.obs_clip)
    a = np.asarray(act, dtype=np.float32)
    layers = list(nets.critic)
    n_act = a.shape[1]
    if nets.action_after_first_layer:
        w0, b0 = layers[0]
        h = np.concatenate([np.maximum(x @ w0.T + b0, 0.0), a], axis=1)
        rest = layers[1:]
    else:
        h = np.concatenate([x, a], axis=1)
        rest = layers
    masks = []
    for w, b in rest[:-1]:
        z = h @ w.T + b
        masks.append(z > 0)
        h = np.maximum(z, 0.0)
    w_out, b_out = rest[-1]
    q = (h @ w_out.T + b_out)[:, 0]
    g = np.broadcast_to(w_out[0], (len(q), w_out.shape[1])).astype(np.float32)  # dQ/dh of the last hidden layer
    for (w, _), m in zip(reversed(rest[:-1]), reversed(masks)):
        g = (g * m) @ w  # back through ReLU and the layer: dQ/d(its input)
    return q, g[:, -n_act:]


def actor_output_grad_norm(nets: Nets, obs: np.ndarray) -> float:
    """Norm of the actor loss's gradient (mean -Q(s, tanh(u(s)))) w.r.t. the actor's output-layer weights and bias,
    with torch's float32 tanh backward: exactly 0 when every component is saturated in float32."""
    u = pre_tanh(nets, obs)
    a = np.tanh(u.astype(np.float32))
    _, dq = q_and_action_grad(nets, obs, a)
    dl_du = -dq * tanh_grad_factor(u) / len(obs)
    h = _clip(obs, nets.obs_clip)
    for w, b in nets.actor[:-1]:
        h = np.maximum(h @ w.T + b, 0.0)
    gw, gb = dl_du.T @ h, dl_du.sum(axis=0)
    return float(np.sqrt(np.sum(gw.astype(np.float64) ** 2) + np.sum(gb.astype(np.float64) ** 2)))


def log10_tanh_grad(u: np.ndarray) -> np.ndarray:
    """log10 of 1 - tanh(u)^2 = sech(u)^2, exact for any |u| (no rounding to 0): log10 4 - 2 (|u| + ln(1 + e^-2|u|)) / ln 10."""
    a = np.abs(np.asarray(u, dtype=np.float64))
    return np.log10(4.0) - 2.0 * (a + np.log1p(np.exp(-2.0 * a))) / np.log(10.0)


def inward(a: np.ndarray, dq_da: np.ndarray) -> np.ndarray:
    """Per component: the critic's gradient points back into the range (down at a high bound, up at a low one)."""
    return np.sign(dq_da) == -np.sign(np.asarray(a))


# --- episodes and HER relabelling ---------------------------------------------------------------
def chronological(n: int, pos: int, full: bool) -> np.ndarray:
    """Indices of a circular buffer of capacity ``n`` (next write at ``pos``) from the oldest row to the newest."""
    return (np.arange(n) + pos) % n if full else np.arange(pos)


def episodes(ep_start: np.ndarray, ep_length: np.ndarray, order: np.ndarray) -> list[np.ndarray]:
    """Rows of each finished episode (row indices, oldest first) of a HER buffer, given its chronological ``order``."""
    out: list[np.ndarray] = []
    n = len(ep_start)
    seen: set[int] = set()
    for r in order:
        length = int(ep_length[r])
        start = int(ep_start[r])
        if length <= 0 or start in seen or r != start:
            continue
        seen.add(start)
        out.append((start + np.arange(length)) % n)
    return out


def future_goal_range(t: int, length: int) -> tuple[int, int]:
    """[lo, hi) of the episode steps j whose next achieved goal SB2 ``future`` may give transition t (sb2_compat):
    s_{t+1} .. s_{T-1}, and s_T for the last transition only (:class:`armrepro.rl.her.SB2HerReplayBuffer`)."""
    return t, max(length - 1, t + 1)


InsideFn = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (achieved (..., 2), goal (..., 2)) [rad] -> bool


def relabel_inside_share(next_achieved: np.ndarray, inside: InsideFn) -> tuple[float, np.ndarray]:
    """Exact share of one episode's HER ``future`` relabels that put the hand inside its new goal, and per
    transition t the share over its goal choices (uniform over :func:`future_goal_range`).

    ``next_achieved`` (T, 2): the next achieved goal of each transition; the goal of a relabel is
    ``next_achieved[j]``, its reward is evaluated at ``next_achieved[t]``.
    """
    ag = np.asarray(next_achieved, dtype=np.float64)
    T = len(ag)
    per_t = np.empty(T)
    for t in range(T):
        lo, hi = future_goal_range(t, T)
        per_t[t] = float(np.mean(inside(np.broadcast_to(ag[t], (hi - lo, 2)), ag[lo:hi])))
    return float(per_t.mean()), per_t


def relabel_reward(inside_share: float, step_reward: float, target_reward: float, penalty: float = 0.0) -> float:
    """Mean relabelled reward [-] of the additive reward (-0.1 + 1 inside) at an inside share; ``penalty`` <= 0 is
    the activation term relabelled rows keep (0 under ``her.relabel_penalty=false``, SB2 2.10.0)."""
    return step_reward + target_reward * inside_share + penalty


# --- saturation over time ----------------------------------------------------------------------------
def sustained_onset(flags: Sequence[bool] | np.ndarray) -> int | None:
    """First index from which every later flag is True (None if the last one is False or there are none)."""
    f = np.asarray(flags, dtype=bool)
    if f.size == 0 or not f[-1]:
        return None
    false = np.flatnonzero(~f)
    return 0 if false.size == 0 else int(false[-1]) + 1


def first_true(flags: Sequence[bool] | np.ndarray) -> int | None:
    """First index whose flag is True (None if none is)."""
    idx = np.flatnonzero(np.asarray(flags, dtype=bool))
    return int(idx[0]) if idx.size else None


def bounds_return(k: int, n_steps: int, step_reward: float, activation_weight: float) -> float:
    """Return [-] of a reach of ``n_steps`` with ``k`` excitations at 1, the rest at 0 and the hand never inside."""
    return n_steps * (step_reward - activation_weight * np.sqrt(k))


def bounds_pattern(mean_return: float, n_steps: int, step_reward: float, activation_weight: float,
                   n_muscles: int = 6, tol: float = 0.005) -> int | None:
    """k when an evaluation's mean return is within ``tol`` of :func:`bounds_return` for k muscles at 1, else None.

    ``tol`` 0.005 is half of what one step inside a target adds to the mean return of 100 reaches (+1 / 100)."""
    for k in range(n_muscles + 1):
        if abs(mean_return - bounds_return(k, n_steps, step_reward, activation_weight)) <= tol:
            return k
    return None


# --- hand motion ------------------------------------------------------------------------------
def path_length(xy: np.ndarray) -> float:
    """Length [m] of the polyline through hand positions ``xy`` (T, 2) [m]."""
    d = np.diff(np.asarray(xy, dtype=np.float64), axis=0)
    return float(np.sum(np.hypot(d[:, 0], d[:, 1])))


def excursion(xy: np.ndarray) -> float:
    """Largest distance [m] of the hand from its first position in ``xy`` (T, 2) [m]."""
    p = np.asarray(xy, dtype=np.float64)
    return float(np.max(np.hypot(*(p - p[0]).T))) if len(p) else 0.0


def in_box(q: np.ndarray, low: float, high: float) -> np.ndarray:
    """Per posture (..., 2) [rad]: both joint angles inside [low, high] (the target distribution's box)."""
    q = np.asarray(q)
    return np.all((q >= low) & (q <= high), axis=-1)


__all__ = [
    "SAT_HIGH", "SAT_LOW", "TANH_F32_ZERO_GRAD", "InsideFn", "Layer", "Nets", "actor_output_grad_norm",
    "bounds_pattern", "bounds_return", "buffer_share", "chance_saturation", "chronological", "episodes",
    "excitation", "excursion", "first_true", "future_goal_range", "in_box", "inward", "log10_tanh_grad", "path_length",
    "policy_share", "pre_tanh", "q_and_action_grad", "relabel_inside_share", "relabel_reward", "saturated",
    "sustained_onset", "tanh_grad_factor",
]
