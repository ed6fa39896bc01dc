# @package _global_
# Reading "soft-joint-limits". Paper §II.A names the model's joints but not what happens at the ends
# of their range; the failed controllers "remain nearly motionless near the limits of motion"
# (§IV.A). Our default stops a joint rigidly at its limit (docs/model.md, "Joint limits"). This
# reading makes the limits soft as MuJoCo does, with MuJoCo's defaults (solref 0.02 s, damping
# ratio 1; solimp 0.9, 0.95, 0.001 rad, 0.5, 2: arm.limit_timeconst, arm.limit_dampratio and
# arm.limit_solimp), which MuJoCo's own 2-link 6-muscle arm (model/tendon_arm/arm26.xml, joints
# limited="true") uses: past a limit the joint meets a critically damped spring-like constraint
# force with a 20 ms time constant instead of a wall.
readings:
  soft-joint-limits: true
arm:
  joint_stops: soft
