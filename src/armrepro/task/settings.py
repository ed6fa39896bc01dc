"""Settings of the reach task (``ArmReachEnv``): the one place their defaults live (paper values)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum


class RewardMode(StrEnum):
    """How the +1 target reward combines with the -0.1 step reward (see ``ArmReachEnv``)."""

    additive = "additive"  # -0.1 + 1 = 0.9 inside the target
    replace = "replace"  # +1 instead of -0.1 inside the target
    entry = "entry"  # -0.1 every step, plus +1 once per reach: the step the hand first enters the target


@dataclass
class EnvConf:
    """Settings of ``ArmReachEnv`` (strength and arm are separate: ``Config.strength``, ``Config.arm``)."""

    target_radius: float = 0.075  # m, paper §II.B
    timeout: float = 1.0  # s, one reach (50 control steps of 20 ms)
    dwell: float = 0.1  # s, time inside the target that counts as success
    n_sub: int = 20  # Euler sub-steps per 20 ms control step
    step_reward: float = -0.1
    target_reward: float = 1.0
    activation_weight: float = 0.245  # per unit of ||u||_2
    reward_mode: RewardMode = RewardMode.additive
    terminate_on_success: bool = False
    goal_low: float = math.radians(20.0)  # rad, lower bound of target (and start) joint angles
    goal_high: float = math.radians(90.0)  # rad, upper bound of target (and start) joint angles
