# @package _global_
# Reading "das3-hill": the Hill-curve constants of the same group's DAS3 model instead of OpenSim's
# VandenBogert2011Muscle: force-length width 0.56 and eccentric force plateau 1.5. The paper says only
# "The actuators were represented by Hill muscle models" (§II.A; docs/model.md, "Force-length,
# force-velocity, passive force").
readings:
  das3-hill: true
arm:
  fl_width: 0.56
  fv_g_max: 1.5
