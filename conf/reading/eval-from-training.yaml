# @package _global_
# Reading "eval-from-training". Paper §II.D: "Every 5 minutes of simulated training time, and at the
# end of training, evaluation was performed for 100 reaches." It does not say where the arm is when
# an evaluation begins. Our default starts the first reach of every evaluation from a rest posture
# drawn with the evaluation's seed (the later reaches start where the previous one ended). This
# reading starts it from the training arm's state at that moment (in the stages: at the end of
# training, from the run's final_state/); the targets stay the seeded ones. A failed controller
# parked on a stop then begins its evaluation there, not at a fresh posture in the target box.
readings:
  eval-from-training: true
evaluation:
  start: training
