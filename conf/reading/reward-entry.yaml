# @package _global_
# Reading "reward-entry". Paper §II.B: "During each step, the reinforcement learning agent was given
# a reward of -0.1 [...]. When the endpoint of the arm reached the target region, the agent was given
# a reward of 1." "Reached" can name the event, not the state: this reading gives the +1 once per
# reach, on the step the hand first enters the target from outside, and -0.1 on every step
# (armrepro.task.ArmReachEnv.step_base_reward). HER's relabelled rewards stay the goal-pair reward
# (-0.1 + 1 inside): stable-baselines 2.10.0 recomputed them as compute_reward(goal, achieved, None),
# which cannot know the reach's history, so no HER of the paper's version could relabel an entry.
readings:
  reward-entry: true
env:
  reward_mode: entry
