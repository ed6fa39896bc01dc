"""K reaching arms stepped with one ``kernel.step_batch`` call per control step.

Per seed, the same task as :class:`armrepro.task.ArmReachEnv` (this class reuses an instance of it
for parameters, geometry and reward): observation, excitations clipped to [0, 1], reward
``step_reward (+ target_reward inside, or on the reach's first entry) - activation_weight ||u||``, ``in_target``, truncation after
``n_steps``, success / time to target by :func:`armrepro.task.protocol.reach_outcome`, optional
termination on success, and reach continuity (a soft reset draws only a new target).

Seeding scheme: seed k has its own ``numpy.random.Generator`` built exactly as Gymnasium's
``reset(seed=s_k)`` builds ``np_random`` (``PCG64(SeedSequence(s_k))``), and draws from it exactly
what ``ArmReachEnv`` draws (hard reset: start posture then target; soft reset: target). So a
``BatchedArmEnv`` seeded with ``[s_0, ..., s_{K-1}]`` and K ``ArmReachEnv`` reset with ``seed=s_k``
see the same targets; stepped with the same actions they give the same observations, rewards and
outcomes (the physics is the same compiled function, called once for all K arms). The training env
of the SB3 backend is reset with ``seed=cfg.seed`` by SB3, so the batched training env seeded with
the run seeds sees the same target sequence as the SB3 backend would.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium.utils import seeding

from armrepro.arm import kernel
from armrepro.arm.params import N_MUSCLES, STATE_SIZE
from armrepro.task import ArmReachEnv
from armrepro.task.observation import OBS_DIM, OBS_KEYS, OBS_LAYOUT, OBS_SLICES
from armrepro.task.protocol import reach_outcome, sample_goals


_AG = OBS_SLICES["achieved_goal"]  # the hand's joint angles in a flat observation


class StepOut(NamedTuple):
    """Result of one step of K arms (``obs`` is the post-step observation, before any reset)."""

    obs: np.ndarray  # (K, 8) float32 flat observation
    reward: np.ndarray  # (K,) float64
    terminated: np.ndarray  # (K,) bool
    truncated: np.ndarray  # (K,) bool
    penalty: np.ndarray  # (K,) float64, info["activation_penalty"]
    in_target: np.ndarray  # (K,) bool
    success: np.ndarray  # (K,) bool, valid where the reach ended
    time_to_target: np.ndarray  # (K,) float64, NaN unless a reach ended successfully


class BatchedArmEnv:
    """K copies of ``ArmReachEnv(**env_kwargs)`` in lockstep (see the module docstring)."""

    def __init__(self, n_seeds: int, env_kwargs: dict[str, Any] | None = None) -> None:
        self.task = ArmReachEnv(**(env_kwargs or {}))
        t = self.task
        self.n_seeds = K = int(n_seeds)
        self.params, self.n_steps, self.dt = t.params, t.n_steps, t.params.dt
        self._mus, self._sc = t.params.packed
        self.x = np.zeros((K, STATE_SIZE))
        self._x_next = np.zeros((K, STATE_SIZE))
        self._u = np.zeros((K, N_MUSCLES))
        self.goal = np.zeros((K, 2), dtype=np.float32)
        self.goal_xy = np.zeros((K, 2))
        self.t = np.zeros(K, dtype=np.int64)
        self.flags: list[list[bool]] = [[] for _ in range(K)]
        self.rngs: list[np.random.Generator] = []

    # --- per-seed helpers -----------------------------------------------------------------
    def _inside(self, k: int, ag: np.ndarray) -> bool:
        hx, hy = self.task.hand(float(ag[0]), float(ag[1]))
        return math.hypot(hx - self.goal_xy[k, 0], hy - self.goal_xy[k, 1]) < self.task.target_radius

    def _new_goal(self, k: int) -> None:
        g = sample_goals(self.rngs[k], self.task.goal_low, self.task.goal_high).astype(np.float32)
        self.goal[k] = g
        self.goal_xy[k] = self.task.hand(float(g[0]), float(g[1]))
        self.t[k] = 0

    def obs(self) -> np.ndarray:
        """Flat observations (K, 8): [achieved_goal, desired_goal, (q, dq)], float32."""
        out = np.empty((self.n_seeds, OBS_DIM), dtype=np.float32)
        for key in OBS_KEYS:  # armrepro.task.observation: each key copies a part of the arm state or the target
            entry = OBS_LAYOUT[key]
            out[:, OBS_SLICES[key]] = (self.x if entry.source == "state" else self.goal)[:, entry.source_slice]
        return out

    # --- API ------------------------------------------------------------------------------
    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Hard reset of every arm with its seed (= ``ArmReachEnv.reset(seed=s_k)``); flat obs (K, 8)."""
        if len(seeds) != self.n_seeds:
            raise ValueError(f"need {self.n_seeds} seeds, got {len(seeds)}")
        self.rngs = [seeding.np_random(int(s))[0] for s in seeds]
        for k in range(self.n_seeds):
            self.x[k] = 0.0
            self.x[k, :2] = sample_goals(self.rngs[k], self.task.goal_low, self.task.goal_high)
            self._new_goal(k)
        obs = self.obs()
        self.flags = [[self._inside(k, obs[k, _AG])] for k in range(self.n_seeds)]
        return obs

    def set_states(self, states: np.ndarray) -> np.ndarray:
        """Put every arm in ``states`` (K, 10), targets kept (= ``ArmReachEnv.reset(options={"state", "goal"})``); obs."""
        states = np.asarray(states, dtype=np.float64)
        if states.shape != self.x.shape or not np.all(np.isfinite(states)):
            raise ValueError(f"states must be {self.x.shape} finite numbers")
        self.x[:] = states
        self.t[:] = 0
        obs = self.obs()
        self.flags = [[self._inside(k, obs[k, _AG])] for k in range(self.n_seeds)]
        return obs

    def reset_seeds(self, which: np.ndarray) -> np.ndarray:
        """Soft reset (new target, arm kept) of the seeds where ``which`` is true; flat obs (K, 8)."""
        for k in np.flatnonzero(which):
            self._new_goal(int(k))
        obs = self.obs()
        for k in np.flatnonzero(which):
            self.flags[k] = [self._inside(int(k), obs[k, _AG])]
        return obs

    def step(self, action: np.ndarray) -> StepOut:
        """Apply excitations (K, 6) for one control step (no automatic reset)."""
        u = self._u
        u[:] = action
        if not np.all(np.isfinite(u)):
            raise ValueError("actions must be finite")
        np.clip(u, 0.0, 1.0, out=u)
        kernel.step_batch(self.x, u, self._mus, self._sc, self.dt, self.task.n_sub, self._x_next)
        self.x, self._x_next = self._x_next, self.x
        self.t += 1
        obs = self.obs()
        K, task = self.n_seeds, self.task
        inside = np.zeros(K, dtype=bool)
        penalty = np.empty(K)
        reward = np.empty(K)
        terminated = np.zeros(K, dtype=bool)
        truncated = self.t >= self.n_steps
        success = np.zeros(K, dtype=bool)
        ttt = np.full(K, math.nan)
        for k in range(K):
            ins = self._inside(k, obs[k, _AG])
            inside[k] = ins
            self.flags[k].append(ins)
            pen = -task.activation_weight * math.sqrt(float(u[k] @ u[k]))
            penalty[k] = pen
            reward[k] = task.step_base_reward(self.flags[k]) + pen
            if task.terminate_on_success or truncated[k]:
                ok, tt = reach_outcome(self.flags[k], self.dt, task.dwell, task.timeout)
                terminated[k] = task.terminate_on_success and ok
                if terminated[k] or truncated[k]:
                    success[k], ttt[k] = ok, tt
        return StepOut(obs, reward, terminated, truncated, penalty, inside, success, ttt)

    def state_dict(self) -> dict[str, Any]:
        """Arm states, targets, reach clocks and RNG states (for checkpoints)."""
        return {"x": self.x.copy(), "goal": self.goal.copy(), "goal_xy": self.goal_xy.copy(), "t": self.t.copy(),
                "flags": [list(f) for f in self.flags], "rngs": [g.bit_generator.state for g in self.rngs]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.x[:] = state["x"]
        self.goal[:] = state["goal"]
        self.goal_xy[:] = state["goal_xy"]
        self.t[:] = state["t"]
        self.flags = [list(f) for f in state["flags"]]
        self.rngs = []
        for st in state["rngs"]:
            g = np.random.Generator(np.random.PCG64())
            g.bit_generator.state = st
            self.rngs.append(g)


__all__ = ["BatchedArmEnv", "StepOut"]
