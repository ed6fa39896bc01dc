"""The reach task: the Gymnasium goal environment and the paper's evaluation protocol.

``ArmReachEnv`` (numba kernel) loads on first use, so ``armrepro.task.settings`` stays light.
"""

from typing import Any

import gymnasium as gym

from armrepro.task.protocol import reach_outcome, sample_goals
from armrepro.task.settings import EnvConf, RewardMode

ENV_ID = "armrepro/ArmReach-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="armrepro.task.env:ArmReachEnv")


def __getattr__(name: str) -> Any:
    """Load the environment class on first access."""
    if name == "ArmReachEnv":
        from armrepro.task.env import ArmReachEnv

        return ArmReachEnv
    raise AttributeError(f"module 'armrepro.task' has no attribute {name!r}")


__all__ = ["ENV_ID", "ArmReachEnv", "EnvConf", "RewardMode", "reach_outcome", "sample_goals"]
