# @package _global_
# Reading "shared-hparams". Paper §II.C.5: "Hyperparameters were tuned manually for the TD3-HER
# condition and held constant across all conditions." The keyword arguments that stable-baselines
# 2.10.0's DDPG and TD3 share (gamma, tau, batch_size, buffer_size, random_exploration,
# action_noise, policy_kwargs) take TD3's values in DDPG too. Of these only tau differs between our
# defaults (DDPG 0.001, TD3 0.005; the others are equal or absent in both), so for TD3 this reading
# changes nothing and its TD3 runs are the baseline's.
readings:
  shared-hparams: true
algo:
  tau: 0.005
