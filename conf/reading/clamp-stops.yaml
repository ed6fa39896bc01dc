# @package _global_
# Reading "clamp-stops": the joint stops of MotorNet's TwoDofArm, this project's default until the
# stop fix (docs/model.md, "Joint limits"). Paper §II.A names the model's joints but not what
# happens at the ends of their range. After each Euler sub-step a joint beyond its range is put
# back on the limit and its outward velocity is dropped; the other joint keeps the acceleration of
# the free arm, so a torque at a locked elbow still turns the shoulder (docs/model.md, "A flaw of
# the clamp, measured"). Kept so that every earlier result stays one override away.
readings:
  clamp-stops: true
arm:
  joint_stops: clamp
