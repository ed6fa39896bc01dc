# @package _global_
# Reading "euler-single-step". Paper §II.A: "Simulations were performed using forward Euler
# approximation, with model states updated every 20 ms": read literally, one Euler step per control
# step (env.n_sub=1) instead of our 20 sub-steps of 1 ms (docs/model.md, "Integration and sub-steps":
# the stiff muscles make a 20 ms step chatter). Reported as a failure if it fails.
readings:
  euler-single-step: true
env:
  n_sub: 1
