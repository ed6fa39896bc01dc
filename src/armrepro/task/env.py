"""ArmReachEnv: the paper's reaching task on the 6-muscle arm as a Gymnasium goal environment."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from armrepro.arm import ArmParams, endpoint, hand_point, kernel
from armrepro.arm.params import DEFAULT_STRENGTH, N_MUSCLES, STATE_SIZE
from armrepro.task.observation import ACT_DIM, OBS_KEYS, OBS_LAYOUT, box_bounds
from armrepro.task.protocol import _steps, reach_outcome, sample_goals
from armrepro.task.settings import EnvConf, RewardMode

REWARD_MODES = tuple(m.value for m in RewardMode)
PENALTY_KEY = "activation_penalty"


class ArmReachEnv(gym.Env):
    """Reach to random targets with the planar 6-muscle arm (Crowder et al. 2021).

    ## Action Space

    ``Box(0, 1, (6,), float32)``: muscle excitations in the order of ``MUSCLE_NAMES`` (AD, PD, BRA,
    TRIsh, BIC, TRIl), clipped to [0, 1] and held for one control step of ``dt`` = 0.02 s.

    ## Observation Space

    A ``Dict`` of three float32 ``Box`` entries. Muscle activations are never observed. Flattened with
    sorted keys (SB3's ``CombinedExtractor``, the batched backend and the exported ONNX actor), the
    elements are (their one definition: ``armrepro.task.observation.OBS_LAYOUT``):

    | Index | Key and element      | Meaning                    | Unit  | Range (box bounds)       |
    |-------|----------------------|----------------------------|-------|--------------------------|
    | 0     | achieved_goal.q1     | current shoulder angle     | rad   | [0, 2.443] (0..140 deg)  |
    | 1     | achieved_goal.q2     | current elbow angle        | rad   | [0, 2.793] (0..160 deg)  |
    | 2     | desired_goal.q1      | target shoulder angle      | rad   | [0, 2.443]               |
    | 3     | desired_goal.q2      | target elbow angle         | rad   | [0, 2.793]               |
    | 4     | observation.q1       | current shoulder angle     | rad   | [0, 2.443]               |
    | 5     | observation.q2       | current elbow angle        | rad   | [0, 2.793]               |
    | 6     | observation.dq1      | shoulder angular velocity  | rad/s | (-inf, inf)              |
    | 7     | observation.dq2      | elbow angular velocity     | rad/s | (-inf, inf)              |

    The angle bounds are the joint limits ``params.q_min`` .. ``params.q_max`` (defaults shown).
    ``achieved_goal`` repeats ``observation[:2]``; ``desired_goal`` holds the target joint angles (the
    paper's "goal state"), drawn uniformly in [``goal_low``, ``goal_high``]^2 (20..90 deg by default).

    ## Rewards

    Per step, after the action: ``step_reward`` (-0.1) every step, ``target_reward`` (+1) when the
    hand endpoint is inside the target, and ``-activation_weight * ||u||_2`` (0.245) of the
    commanded excitations u. The paper's sentence admits three readings of the +1:
    ``reward_mode="additive"`` (default) gives -0.1 + 1 = 0.9 inside, ``"replace"`` gives +1 inside
    instead of -0.1 (:meth:`base_reward`), ``"entry"`` gives the +1 once per reach, on the step the
    hand first enters the target from outside (:meth:`step_base_reward`). The activation term travels
    in ``info["activation_penalty"]``, so that :meth:`compute_reward` (used by HER relabelling)
    reproduces the step reward exactly, except under ``"entry"``: a reward that depends on the reach's
    history cannot be computed from a goal pair, so there :meth:`compute_reward` gives what a goal pair
    can (the additive reward, as stable-baselines 2.10.0's ``compute_reward(goal, achieved, None)``
    would have had to).

    ## Success

    The hand endpoint is inside the target when it is closer than ``target_radius`` (0.075 m) to the
    target's endpoint; a reach succeeds when it stays inside for ``dwell`` (0.1 s), see
    :func:`armrepro.task.protocol.reach_outcome` (``info["is_success"]``, ``info["time_to_target"]``).

    ## Starting State and Episode End

    One episode = one reach of ``timeout`` seconds (50 steps), ending ``truncated``; never terminal
    unless ``terminate_on_success``. The arm **starts each reach where the previous one ended**:
    ``reset()`` only draws a new target. A first reset, ``reset(seed=...)`` or
    ``reset(options={"hard": True})`` draws the start posture from the goal distribution at rest.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        config: EnvConf | None = None,
        *,
        strength: float = DEFAULT_STRENGTH,
        params: ArmParams | None = None,
        render_mode: str | None = None,
    ) -> None:
        """Task settings ``config`` (default ``EnvConf()``), arm ``params`` (default the paper's) at ``strength``."""
        c = EnvConf() if config is None else config
        reward_mode = str(c.reward_mode)
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {c.reward_mode!r}")
        if not c.target_radius > 0.0:
            raise ValueError(f"target_radius must be positive [m], got {c.target_radius!r}")
        if not isinstance(c.n_sub, (int, np.integer)) or c.n_sub < 1:
            raise ValueError(f"n_sub must be a positive integer, got {c.n_sub!r}")
        self.config = c
        self.render_mode = render_mode
        self.params = ArmParams(strength=strength) if params is None else replace(params, strength=strength)
        p = self.params
        goal_low, goal_high = c.goal_low, c.goal_high
        if not (goal_low < goal_high and all(p.q_min[j] <= goal_low and goal_high <= p.q_max[j]
                                             for j in range(2))):
            raise ValueError(
                f"goal range [{goal_low}, {goal_high}] rad must lie inside the joint limits "
                f"{p.q_min}..{p.q_max} rad"
            )
        self.target_radius = float(c.target_radius)
        self.n_sub = int(c.n_sub)
        self.timeout = float(c.timeout)
        self.dwell = float(c.dwell)
        self.n_steps = _steps(c.timeout, p.dt, "timeout")
        if self.n_steps < 1 or _steps(c.dwell, p.dt, "dwell") > self.n_steps:
            raise ValueError(f"need 0 <= dwell ({c.dwell}) <= timeout ({c.timeout}) and timeout >= dt")
        self.step_reward = float(c.step_reward)
        self.target_reward = float(c.target_reward)
        self.activation_weight = float(c.activation_weight)
        self.reward_mode = reward_mode
        self.goal_low, self.goal_high = float(goal_low), float(goal_high)
        self.terminate_on_success = bool(c.terminate_on_success)

        self.observation_space = spaces.Dict(
            {k: spaces.Box(*box_bounds(k, p.q_min, p.q_max), dtype=np.float32) for k in OBS_KEYS}
        )
        self.action_space = spaces.Box(0.0, 1.0, shape=(ACT_DIM,), dtype=np.float32)
        #: (key, copied from the arm state (else the target), the part copied) per observation key
        self._obs_parts = [(k, OBS_LAYOUT[k].source == "state", OBS_LAYOUT[k].source_slice) for k in OBS_KEYS]

        self._mus, self._sc = p.packed
        self._x = np.zeros((1, STATE_SIZE))  # current arm state, kept across resets
        self._x_next = np.zeros((1, STATE_SIZE))
        self._u = np.zeros((1, N_MUSCLES))
        self._has_state = False
        self._goal = np.zeros(2, dtype=np.float32)
        self._goal_xy = (0.0, 0.0)
        self._flags: list[bool] = []
        self._t = 0
        self._done = True

    # --- geometry and reward --------------------------------------------------------------
    def hand(self, q1: float, q2: float) -> tuple[float, float]:
        """Hand endpoint (x, y) [m] of the joint angles q1, q2 [rad] of this env's arm (shoulder at 0)."""
        return hand_point(self.params.upper_arm_length, self.params.endpoint_from_elbow, q1, q2)

    def _inside(self, achieved: np.ndarray) -> bool:
        hx, hy = self.hand(float(achieved[0]), float(achieved[1]))
        return math.hypot(hx - self._goal_xy[0], hy - self._goal_xy[1]) < self.target_radius

    def base_reward(self, inside: np.ndarray | bool) -> np.ndarray | float:
        """Step reward before the activation penalty [-], from in-target flag(s) (bool or (...,) bool).

        ``step_reward`` (-0.1) plus ``target_reward`` (+1) inside (``reward_mode="additive"``, and
        ``"entry"`` for a goal pair), or ``target_reward`` inside instead of ``step_reward``
        (``"replace"``); float64.
        """
        if self.reward_mode == "replace":
            return np.where(inside, self.target_reward, self.step_reward)
        # "additive", and "entry" whose once-per-reach +1 a goal pair cannot see (step_base_reward)
        return self.step_reward + self.target_reward * np.asarray(inside, dtype=np.float64)

    def step_base_reward(self, flags: list[bool]) -> float:
        """Reward before the penalty [-] of the step that appended ``flags[-1]`` (the reach's in-target flags).

        :meth:`base_reward` of ``flags[-1]``, except under ``reward_mode="entry"``: ``step_reward``
        plus ``target_reward`` only if this step is the reach's first from outside to inside.
        """
        if self.reward_mode != "entry":
            return float(self.base_reward(flags[-1]))
        entered = len(flags) >= 2 and flags[-1] and not flags[-2]
        first = entered and not any(flags[k] and not flags[k - 1] for k in range(1, len(flags) - 1))
        return self.step_reward + (self.target_reward if first else 0.0)

    # --- public state ---------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """Copy of the full arm state [q1, q2, dq1, dq2, a1..a6] (SI units)."""
        return self._x[0].copy()

    @property
    def goal(self) -> np.ndarray:
        """Target joint angles [rad] (float32, as observed)."""
        return self._goal.copy()

    @property
    def goal_position(self) -> np.ndarray:
        """Target centre in the plane [m]."""
        return np.array(self._goal_xy)

    @property
    def hand_position(self) -> np.ndarray:
        """Current hand endpoint [m]."""
        return np.array(self.hand(self._x[0, 0], self._x[0, 1]))

    def _obs(self) -> dict[str, np.ndarray]:
        x = self._x[0]
        return {k: x[part].astype(np.float32) if from_state else self._goal[part].copy()
                for k, from_state, part in self._obs_parts}

    # --- Gymnasium API --------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start a reach: new target; the arm stays where it is unless this is a hard reset.

        ``options``: ``hard`` (bool) redraws the start posture at rest; ``state`` (10,) sets the
        full arm state; ``goal`` (2,) [rad] sets the target instead of drawing it.
        """
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"hard", "state", "goal"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; allowed: hard, state, goal")
        if "state" in options:
            state = np.asarray(options["state"], dtype=np.float64)
            if state.shape != (STATE_SIZE,) or not np.all(np.isfinite(state)):
                raise ValueError(f"options['state'] must be {STATE_SIZE} finite numbers")
            self._x[0] = state
            self._has_state = True
        elif seed is not None or options.get("hard", False) or not self._has_state:
            self._x[0] = 0.0
            self._x[0, :2] = sample_goals(self.np_random, self.goal_low, self.goal_high)
            self._has_state = True
        if "goal" in options:
            goal = np.asarray(options["goal"], dtype=np.float64)
            if goal.shape != (2,) or not np.all(np.isfinite(goal)):
                raise ValueError("options['goal'] must be 2 finite joint angles [rad]")
        else:
            goal = sample_goals(self.np_random, self.goal_low, self.goal_high)
        self._goal = goal.astype(np.float32)
        self._goal_xy = self.hand(float(self._goal[0]), float(self._goal[1]))
        self._t = 0
        self._done = False
        obs = self._obs()
        self._flags = [self._inside(obs["achieved_goal"])]
        return obs, {"in_target": self._flags[0]}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply excitations for one 20 ms control step; see the class docstring for the reward."""
        if self._done:
            raise RuntimeError("the reach has ended: call reset() to start the next one")
        u = self._u[0]
        u[:] = action
        if not np.all(np.isfinite(u)):
            raise ValueError(f"action must be finite, got {action!r}")
        np.clip(u, 0.0, 1.0, out=u)
        kernel.step_batch(self._x, self._u, self._mus, self._sc, self.params.dt, self.n_sub, self._x_next)
        self._x, self._x_next = self._x_next, self._x
        self._t += 1
        obs = self._obs()
        inside = self._inside(obs["achieved_goal"])
        self._flags.append(inside)
        penalty = -self.activation_weight * math.sqrt(float(u @ u))
        reward = self.step_base_reward(self._flags) + penalty
        info: dict[str, Any] = {PENALTY_KEY: penalty, "in_target": inside}
        terminated = False
        truncated = self._t >= self.n_steps
        if self.terminate_on_success or truncated:
            success, ttt = reach_outcome(self._flags, self.params.dt, self.dwell, self.timeout)
            terminated = self.terminate_on_success and success
            if terminated or truncated:
                info["is_success"] = success
                info["time_to_target"] = ttt
                self._done = True
        return obs, reward, terminated, truncated, info

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: dict | list | np.ndarray | None
    ) -> np.ndarray | float:
        """Reward for (achieved, desired) joint-angle goals, (2,) -> float or (B, 2) -> (B,).

        The activation penalty comes from ``info["activation_penalty"]`` (a dict, or one dict per
        row); it is required, so a relabelled transition can never silently lose it.
        """
        ag = np.asarray(achieved_goal, dtype=np.float64)
        dg = np.asarray(desired_goal, dtype=np.float64)
        dist = np.linalg.norm(endpoint(self.params, ag) - endpoint(self.params, dg), axis=-1)
        base = self.base_reward(dist < self.target_radius)
        if info is None:
            raise ValueError(
                f"compute_reward needs info[{PENALTY_KEY!r}] (with SB3 HER set copy_info_dict=True)"
            )
        try:
            if isinstance(info, dict):
                penalty = np.float64(info[PENALTY_KEY])
            else:
                penalty = np.array([i[PENALTY_KEY] for i in info], dtype=np.float64)
        except (KeyError, TypeError) as err:
            raise ValueError(
                f"compute_reward needs info[{PENALTY_KEY!r}] for every transition "
                "(with SB3 HER set copy_info_dict=True)"
            ) from err
        reward = base + penalty
        return float(reward) if np.ndim(reward) == 0 else reward
