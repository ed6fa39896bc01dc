# @package _global_
# Reading "activation-50-66": slow activation dynamics, t_act 50 ms and t_deact 66 ms (Li & Todorov's
# arm model, the slowest of the relatives in docs/model.md, "Activation dynamics"; the paper gives no
# time constants). A force-independent limit on reach speed: the paper's time to target is about
# 0.3 s at both strengths (§III.B-C).
readings:
  activation-50-66: true
arm:
  t_act: 0.050
  t_deact: 0.066
