# @package _global_
# Reading "joint-damping": viscous damping of 1 N m s/rad at each joint, as in the same group's DAS3
# arm model. Paper §II.A: "we used an existing model of the human arm [...] as if moving on a
# frictionless virtual tabletop": the support is frictionless, the joints' own damping is not given.
# Our default has none (docs/model.md, "Frame, state and control"), so co-contraction is the arm's
# only brake.
readings:
  joint-damping: true
arm:
  joint_damping: 1.0
