"""The SB3 classes of the registry's algorithms, with the two stable-baselines 2.10 features SB3 lacks (docs/algorithms.md).

Each row of ``armrepro.algorithms`` names its class here (:func:`sb3_class`); every class takes the
keyword arguments of both mixins below (``armrepro.rl.build.model_kwargs`` passes them to all).

* :class:`RandomExplorationMixin`: SB2's ``random_exploration`` -- at every training step after
  ``learning_starts``, with probability ``random_exploration`` the action is replaced by a uniform
  sample of the action space (no noise); the buffer stores its [-1, 1] scaling. ``predict()`` (and
  so evaluation) never explores: SB3 calls ``_sample_action`` only from ``collect_rollouts``.
* :class:`SplitLRMixin`: SB2 DDPG's separate ``actor_lr`` / ``critic_lr``, applied on top of SB3's
  single ``learning_rate`` before every training phase and right after the model is set up.

Both keep their settings as plain attributes, so ``save()`` / ``load()`` round-trips them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.utils import update_learning_rate

from armrepro.algorithms import ALGORITHMS


class RandomExplorationMixin:
    """SB2 ``random_exploration``: uniform random actions with this probability during training."""

    def __init__(self, *args: Any, random_exploration: float = 0.0, **kwargs: Any) -> None:
        if not 0.0 <= float(random_exploration) <= 1.0:
            raise ValueError(f"random_exploration must be in [0, 1], got {random_exploration!r}")
        self.random_exploration = float(random_exploration)
        super().__init__(*args, **kwargs)

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's action sampling, then replace each env's action by a uniform one w.p. random_exploration."""
        sb3: Any = super()
        action, buffer_action = sb3._sample_action(learning_starts, action_noise, n_envs)
        algo: Any = self  # the mixin is used only with OffPolicyAlgorithm subclasses
        if self.random_exploration > 0.0 and algo.num_timesteps >= learning_starts:
            mask = np.random.rand(n_envs) < self.random_exploration  # np.random is seeded by SB3
            if mask.any():
                rnd = np.array([algo.action_space.sample() for _ in range(n_envs)])
                action, buffer_action = action.copy(), buffer_action.copy()
                action[mask] = rnd[mask]  # uniform over [low, high], no noise
                buffer_action[mask] = algo.policy.scale_action(rnd)[mask]
        return action, buffer_action


class SplitLRMixin:
    """SB2 DDPG ``actor_lr`` / ``critic_lr`` (None = keep SB3's ``learning_rate`` for that net)."""

    def __init__(
        self, *args: Any, actor_lr: float | None = None, critic_lr: float | None = None, **kwargs: Any
    ) -> None:
        self.actor_lr = None if actor_lr is None else float(actor_lr)
        self.critic_lr = None if critic_lr is None else float(critic_lr)
        super().__init__(*args, **kwargs)

    def _apply_split_lr(self) -> None:
        if self.actor_lr is not None:
            update_learning_rate(self.actor.optimizer, self.actor_lr)  # type: ignore[attr-defined]
        if self.critic_lr is not None:
            update_learning_rate(self.critic.optimizer, self.critic_lr)  # type: ignore[attr-defined]

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        self._apply_split_lr()  # correct from construction on, not only after the first train()

    def _update_learning_rate(self, optimizers: Any) -> None:
        # TD3.train calls this before every batch of updates with [actor.optimizer, critic.optimizer]
        super()._update_learning_rate(optimizers)  # type: ignore[misc]
        self._apply_split_lr()


class SB2DDPG(RandomExplorationMixin, SplitLRMixin, DDPG):
    """SB3 DDPG + SB2 ``random_exploration`` + SB2 ``actor_lr`` / ``critic_lr``."""


class SB2TD3(RandomExplorationMixin, SplitLRMixin, TD3):
    """SB3 TD3 + SB2 ``random_exploration`` (split learning rates available, unused by SB2 TD3)."""


class SB2SAC(RandomExplorationMixin, SplitLRMixin, SAC):
    """SB3 SAC (both mixins available; conf/algo/sac.yaml uses neither: SAC explores by its stochastic policy)."""


def sb3_class(name: str) -> type:
    """The SB3 class of algorithm ``name``: the class the registry (``armrepro.algorithms``) names."""
    from armrepro.algorithms import get

    return globals()[get(name).sb3_class]  # a class defined in (or imported into) this module


#: {algorithm name: SB3 class} of every registered algorithm
ALGOS: dict[str, type] = {n: sb3_class(n) for n in ALGORITHMS}

__all__ = ["ALGOS", "RandomExplorationMixin", "SB2DDPG", "SB2SAC", "SB2TD3", "SplitLRMixin", "sb3_class"]
