"""Training callbacks (kept here: ``rl/`` is the only package that imports stable-baselines3)."""

from __future__ import annotations

from typing import Callable

from stable_baselines3.common.callbacks import BaseCallback


class StepCallback(BaseCallback):
    """Calls ``on_step(n)`` after every env step with the number of steps taken (1 per env)."""

    def __init__(self, on_step: Callable[[int], None]) -> None:
        super().__init__()
        self._fn = on_step

    def _on_step(self) -> bool:
        self._fn(self.training_env.num_envs)
        return True
