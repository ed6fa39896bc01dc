# @package _global_
# Reading "relabel-penalty". stable-baselines 2.10.0's HER wrapper recomputes a relabelled
# transition's reward with compute_reward(achieved, desired, info=None), which drops the
# activation penalty (our default, her.relabel_penalty=false); this reading keeps the written reward,
# penalty included, on relabelled transitions too. No effect without HER (no relabelling).
readings:
  relabel-penalty: true
her:
  relabel_penalty: true
