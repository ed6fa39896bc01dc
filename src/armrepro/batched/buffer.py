"""K replay buffers (numpy), with the relabelling of ``armrepro.rl.her`` at sample time.

All K seeds add one transition per control step (lockstep), so the ring position ``pos`` is shared;
everything else (contents, episode bookkeeping, sampling) is per seed. Each seed samples with its
own ``numpy.random.Generator``, so a seed's batches do not depend on K or on the other seeds.

Layout: flat observations (see :mod:`armrepro.batched.nets`), ``obs``/``next_obs`` (K, N, 8),
``act`` (K, N, 6) in [-1, 1], ``rew`` / ``done`` (K, N) float32, and for HER the stored activation
penalty (K, N) float64 plus SB3's ``ep_start`` / ``ep_length``.

HER (``her=HerSpec(...)``), as ``SB2HerReplayBuffer`` (``sb2_compat``) / ``PenaltyHerReplayBuffer``:

* only transitions of finished episodes are sampled (uniformly, with replacement); an episode is
  invalidated as a whole when the ring overwrites its first transition (SB3 ``HerReplayBuffer``);
* ``int(her_ratio * B)`` rows are virtual (her_ratio = 1 - 1/(n_sampled_goal + 1)) and come last;
* ``future`` goal: next achieved goal at j ~ U{t, ..., T-1} (SB3: s_{t+1}..s_T) or, with
  ``sb2_compat``, j ~ U{t, ..., T-2} (s_{t+1}..s_{T-1}; t = T-1 falls back to s_T); also
  ``final`` and ``episode``;
* virtual reward = the env's ``compute_reward(next_ag, goal, info)`` with the stored penalty
  (0 if ``relabel_penalty`` is false); virtual dones = 0 with ``sb2_compat``, else the stored done;
* stored dones are ``terminated or truncated`` (SB2: every reach end is terminal) unless
  ``handle_timeout_termination`` (then a truncation is stored as not done).

Without HER: uniform over the stored transitions (SB3 ``DictReplayBuffer``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from armrepro.arm import endpoint
from armrepro.batched.nets import ACT_DIM, AG, DG, OBS_DIM
from armrepro.config import Config
from armrepro.task import ArmReachEnv


@dataclass(frozen=True)
class HerSpec:
    """HER relabelling options (``Config.her``)."""

    n_sampled_goal: int = 4
    goal_selection_strategy: str = "future"
    sb2_compat: bool = True
    relabel_penalty: bool = True

    @property
    def her_ratio(self) -> float:
        """Share of virtual rows in a batch (SB3: 1 - 1/(n_sampled_goal + 1))."""
        return 1 - (1.0 / (self.n_sampled_goal + 1))


def her_spec_from_config(cfg: Config) -> HerSpec | None:
    """:class:`HerSpec` for ``cfg`` (None without HER)."""
    h = cfg.her
    if not h.enabled:
        return None
    return HerSpec(int(h.n_sampled_goal), str(h.goal_selection_strategy), bool(h.sb2_compat),
                   bool(h.relabel_penalty))


def buffer_size_from_config(cfg: Config) -> int:
    """Real-transition capacity, as :func:`armrepro.rl.build.model_kwargs` chooses it."""
    return int(cfg.her.buffer_size if cfg.her.buffer_size is not None else cfg.algo.buffer_size)


class RewardFn:
    """``ArmReachEnv.compute_reward`` with the penalty given as an array instead of info dicts."""

    def __init__(self, env: ArmReachEnv) -> None:
        self.env = env

    def __call__(self, achieved: np.ndarray, desired: np.ndarray, penalty: np.ndarray) -> np.ndarray:
        """Reward (float64) for goals (..., 2) and penalties (...)."""
        e = self.env
        ag = np.asarray(achieved, dtype=np.float64)
        dg = np.asarray(desired, dtype=np.float64)
        dist = np.linalg.norm(endpoint(e.params, ag) - endpoint(e.params, dg), axis=-1)
        return e.base_reward(dist < e.target_radius) + np.asarray(penalty, dtype=np.float64)


class Batches(NamedTuple):
    """``n`` batches for K seeds: obs/next_obs (n, K, B, 8), act (n, K, B, 6), rew/done (n, K, B, 1)."""

    obs: np.ndarray
    act: np.ndarray
    next_obs: np.ndarray
    rew: np.ndarray
    done: np.ndarray


class BatchedReplayBuffer:
    """K replay buffers of ``capacity`` real transitions each (see the module docstring)."""

    def __init__(self, n_seeds: int, capacity: int, her: HerSpec | None = None,
                 reward_fn: RewardFn | None = None, handle_timeout_termination: bool = False) -> None:
        if her is not None and reward_fn is None:
            raise ValueError("HER needs reward_fn (the env's compute_reward)")
        if her is not None and her.goal_selection_strategy not in ("future", "final", "episode"):
            raise ValueError(f"unknown goal_selection_strategy {her.goal_selection_strategy!r}")
        K, N = int(n_seeds), int(capacity)
        self.n_seeds, self.capacity, self.her, self.reward_fn = K, N, her, reward_fn
        self.handle_timeout_termination = bool(handle_timeout_termination)
        self.obs = np.zeros((K, N, OBS_DIM), dtype=np.float32)
        self.next_obs = np.zeros((K, N, OBS_DIM), dtype=np.float32)
        self.act = np.zeros((K, N, ACT_DIM), dtype=np.float32)
        self.rew = np.zeros((K, N), dtype=np.float32)
        self.done = np.zeros((K, N), dtype=np.float32)
        self.pos, self.full = 0, False
        if her is not None:
            self.penalty = np.zeros((K, N), dtype=np.float64)
            self.ep_start = np.zeros((K, N), dtype=np.int64)
            self.ep_length = np.zeros((K, N), dtype=np.int64)
            self.cur_ep_start = np.zeros(K, dtype=np.int64)

    @property
    def size(self) -> int:
        """Stored transitions per seed."""
        return self.capacity if self.full else self.pos

    @property
    def nbytes(self) -> int:
        """Memory held by the arrays."""
        return sum(v.nbytes for v in vars(self).values() if isinstance(v, np.ndarray))

    def add(self, obs: np.ndarray, next_obs: np.ndarray, act: np.ndarray, rew: np.ndarray,
            terminated: np.ndarray, truncated: np.ndarray, penalty: np.ndarray | None = None) -> None:
        """Store one transition per seed: obs/next_obs (K, 8), act (K, 6) in [-1, 1], rest (K,)."""
        p = self.pos
        ended = np.logical_or(terminated, truncated)
        if self.her is not None:
            old = np.flatnonzero(self.ep_length[:, p] > 0)  # overwriting an old episode: drop all of it
            for k in old:
                idx = np.arange(p, self.ep_start[k, p] + self.ep_length[k, p]) % self.capacity
                self.ep_length[k, idx] = 0
            self.ep_start[:, p] = self.cur_ep_start
            self.penalty[:, p] = 0.0 if (penalty is None or not self.her.relabel_penalty) else penalty
        self.obs[:, p] = obs
        self.next_obs[:, p] = next_obs
        self.act[:, p] = act
        self.rew[:, p] = rew
        # SB3 samples done * (1 - timeout) with timeout = truncated and not terminated
        self.done[:, p] = terminated if self.handle_timeout_termination else ended
        self.pos = p + 1
        if self.pos == self.capacity:
            self.full, self.pos = True, 0
        if self.her is not None:
            for k in np.flatnonzero(ended):
                start, end = int(self.cur_ep_start[k]), self.pos
                if end < start:
                    end += self.capacity
                idx = np.arange(start, end) % self.capacity
                self.ep_length[k, idx] = end - start
                self.cur_ep_start[k] = self.pos

    def sample_indices(self, rngs: Sequence[np.random.Generator], n: int, batch: int) -> tuple[np.ndarray, np.ndarray]:
        """Row indices (n, K, B) for ``n`` batches, and the goal indices (n, K, n_virtual) for HER."""
        K = self.n_seeds
        idx = np.empty((K, n, batch), dtype=np.int64)
        if self.her is None:
            for k, g in enumerate(rngs):
                idx[k] = g.integers(0, self.size, size=(n, batch))
            return idx.transpose(1, 0, 2), np.empty((n, K, 0), dtype=np.int64)
        nv = int(self.her.her_ratio * batch)
        goal_idx = np.empty((K, n, nv), dtype=np.int64)
        strategy = self.her.goal_selection_strategy
        for k, g in enumerate(rngs):
            valid = np.flatnonzero(self.ep_length[k] > 0)
            if valid.size == 0:
                raise RuntimeError("Unable to sample before the end of the first episode")
            rows = valid[g.integers(0, valid.size, size=(n, batch))]
            idx[k] = rows
            v = rows[:, batch - nv:]  # the virtual rows are the last nv
            start, length = self.ep_start[k, v], self.ep_length[k, v]
            if strategy == "final":
                j = length - 1
            elif strategy == "episode":
                j = g.integers(0, length)
            else:
                t = (v - start) % self.capacity
                high = np.maximum(length - 1, t + 1) if self.her.sb2_compat else length
                j = g.integers(t, high)
            goal_idx[k] = (j + start) % self.capacity
        return idx.transpose(1, 0, 2), goal_idx.transpose(1, 0, 2)

    def gather(self, idx: np.ndarray, goal_idx: np.ndarray) -> Batches:
        """The batches of :meth:`sample_indices` (relabelled HER rows last)."""
        _, K, B = idx.shape
        kk = np.arange(K)[None, :, None]
        obs, next_obs = self.obs[kk, idx], self.next_obs[kk, idx]
        act = self.act[kk, idx]
        rew, done = self.rew[kk, idx], self.done[kk, idx]
        if self.her is not None and goal_idx.shape[2] > 0:
            nv = goal_idx.shape[2]
            v = idx[:, :, B - nv:]
            goals = self.next_obs[kk, goal_idx, AG]  # (n, K, nv, 2)
            obs[:, :, B - nv:, DG] = goals
            next_obs[:, :, B - nv:, DG] = goals
            assert self.reward_fn is not None
            r = self.reward_fn(next_obs[:, :, B - nv:, AG], goals, self.penalty[kk, v])
            rew[:, :, B - nv:] = r.astype(np.float32)
            if self.her.sb2_compat:
                done[:, :, B - nv:] = 0.0
        return Batches(obs, act, next_obs, rew[..., None], done[..., None])

    def sample(self, rngs: Sequence[np.random.Generator], n: int, batch: int) -> Batches:
        """``n`` batches of ``batch`` rows per seed, seed k drawn with ``rngs[k]`` only."""
        return self.gather(*self.sample_indices(rngs, n, batch))

    def state_dict(self) -> dict[str, Any]:
        """Arrays and positions (for checkpoints)."""
        return {k: v for k, v in vars(self).items() if isinstance(v, (np.ndarray, int, bool)) and k != "n_seeds"}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        for k, v in state.items():
            setattr(self, k, v)


__all__ = [
    "BatchedReplayBuffer",
    "Batches",
    "HerSpec",
    "RewardFn",
    "buffer_size_from_config",
    "her_spec_from_config",
]
