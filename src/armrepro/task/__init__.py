"""The reach task: the Gymnasium goal environment and the paper's evaluation protocol."""

import gymnasium as gym

from armrepro.task.env import ArmReachEnv
from armrepro.task.protocol import reach_outcome, sample_goals

ENV_ID = "armrepro/ArmReach-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="armrepro.task.env:ArmReachEnv")

__all__ = ["ENV_ID", "ArmReachEnv", "reach_outcome", "sample_goals"]
