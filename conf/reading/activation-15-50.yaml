# @package _global_
# Reading "activation-15-50": slower activation dynamics, t_act 15 ms and t_deact 50 ms. The paper
# does not give its activation time constants (docs/model.md, "Activation dynamics": our 10/40 ms are
# OpenSim's VandenBogert2011Muscle values; 15/50 ms are MotorNet's, a relative listed there).
readings:
  activation-15-50: true
arm:
  t_act: 0.015
  t_deact: 0.050
