# @package _global_
# Reading "reward-replace". Paper §II.B: "During each step, the reinforcement learning agent was given
# a reward of -0.1 [...]. When the endpoint of the arm reached the target region, the agent was given
# a reward of 1." Our default adds the two (0.9 inside); this reading gives +1 instead of -0.1 inside
# (armrepro.task.ArmReachEnv.base_reward).
readings:
  reward-replace: true
env:
  reward_mode: replace
