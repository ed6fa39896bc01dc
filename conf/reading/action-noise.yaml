# @package _global_
# Reading "action-noise": Gaussian noise N(0, 0.2) on the [-1, 1] actions of the training steps that
# follow the policy (SB3 NormalActionNoise; the 30 % random steps stay uniform). Paper Fig 2's legend:
# "epsilon is a noise function", without saying which; the stable-baselines 2.10.0 zoo
# recipe for HER pairs random_exploration 0.3 with normal action noise of std 0.2. Our default has none.
readings:
  action-noise: true
algo:
  action_noise_std: 0.2
