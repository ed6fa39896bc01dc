"""HER replay buffers (docs/algorithms.md#her, ``her.*``).

SB3 relabels at **sample** time: ``int(her_ratio * batch)`` rows of each batch (80 % for
``n_sampled_goal=4``) are virtual; they come **last** in the batch and get their reward from
``env.compute_reward(next_achieved_goal, new_desired_goal, infos)``. ``buffer_size`` counts real
transitions only.

:class:`PenaltyHerReplayBuffer` -- SB3's buffer plus ``relabel_penalty``:

* ``relabel_penalty=True`` (paper's reward): identical to ``HerReplayBuffer``. With
  ``copy_info_dict=True`` each virtual row is rewarded with its own stored info, so it keeps the
  activation penalty ``info["activation_penalty"]`` of the action actually taken.
* ``relabel_penalty=False`` (what SB2 2.10.0 computed: ``compute_reward(goal, ag, None)``): the
  virtual rows' rewards are computed **without** the penalty. Implementation: ``add()`` stores, for
  relabelling only, a copy of each info whose ``activation_penalty`` is 0 (``copy_info_dict`` is
  forced on so the env's ``compute_reward`` still finds the key it requires). Real rows are not
  affected: their reward is the env's step reward stored in ``rewards``, penalty included.

:class:`SB2HerReplayBuffer` -- additionally the two SB2 HER differences that matter (``her.sb2_compat``):
virtual transitions are never terminal, and ``future`` goals come from s_{t+1} .. s_{T-1} (never the
final next state s_T). Residual differences: a transition at t = T-1 falls back to s_T (SB2 makes no
copy of it), goals are fresh at every sample (SB2 froze 4 per transition), and the virtual share is
exactly ``int(0.8 * batch)`` (SB2's is binomial).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.her.goal_selection_strategy import GoalSelectionStrategy

from armrepro.task.env import PENALTY_KEY


class PenaltyHerReplayBuffer(HerReplayBuffer):
    """SB3 ``HerReplayBuffer`` with ``relabel_penalty`` (see the module docstring)."""

    def __init__(self, *args: Any, relabel_penalty: bool = True, **kwargs: Any) -> None:
        self.relabel_penalty = bool(relabel_penalty)
        if not self.relabel_penalty:
            kwargs["copy_info_dict"] = True  # the zero-penalty infos must reach compute_reward
        super().__init__(*args, **kwargs)

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one step; with ``relabel_penalty=False`` the stored infos carry a zero penalty."""
        if not self.relabel_penalty:
            infos = [{**info, PENALTY_KEY: 0.0} for info in infos]  # the reward argument is untouched
        super().add(obs, next_obs, action, reward, done, infos)


class SB2HerReplayBuffer(PenaltyHerReplayBuffer):
    """HER as in SB2 2.10.0: virtual dones = 0 and ``future`` never uses the final next state."""

    def sample(  # type: ignore[override]
        self, batch_size: int, env: VecNormalize | None = None
    ) -> DictReplayBufferSamples:
        """Sample like SB3, then mark the virtual rows (the last ``int(her_ratio*batch)``) non-terminal."""
        data = super().sample(batch_size, env)
        n_virtual = int(self.her_ratio * batch_size)
        if n_virtual > 0:
            data.dones[batch_size - n_virtual:] = 0.0
        return data

    def _sample_goals(self, batch_indices: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
        """``future``: goal = next achieved goal at j in [t, T-2], i.e. states s_{t+1} .. s_{T-1}."""
        if self.goal_selection_strategy != GoalSelectionStrategy.FUTURE:
            return super()._sample_goals(batch_indices, env_indices)
        start = self.ep_start[batch_indices, env_indices]
        length = self.ep_length[batch_indices, env_indices]
        t = (batch_indices - start) % self.buffer_size
        j = np.random.randint(t, np.maximum(length - 1, t + 1))  # t = T-1 -> j = T-1 (s_T, no SB2 copy)
        return self.next_observations["achieved_goal"][(j + start) % self.buffer_size, env_indices]


__all__ = ["PenaltyHerReplayBuffer", "SB2HerReplayBuffer"]
