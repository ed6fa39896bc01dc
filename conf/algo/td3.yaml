# SB2 2.10.0 TD3 defaults (docs/algorithms.md#ddpg-and-td3-settings) -> armrepro.rl.algos.SB2TD3
name: td3
random_exploration: 0.3          # paper
action_noise_std: 0.0            # no action noise (SB2 zoo default; reading action-noise: 0.2)
gamma: 0.99                      # SB2 TD3 default
learning_rate: 3.0e-4            # SB2 TD3 default (actor = critics)
actor_lr: null
critic_lr: null
buffer_size: 50000               # SB2 default
batch_size: 128                  # SB2 TD3 default
tau: 0.005                       # SB2 TD3 default
train_freq: 100                  # SB2 TD3 default
gradient_steps: 100              # SB2 TD3 default
learning_starts: 100             # SB2 TD3 default (uniform warm-up)
policy_delay: 2                  # SB2 TD3 default
target_policy_noise: 0.2         # SB2 TD3 default
target_noise_clip: 0.5           # SB2 TD3 default
net_arch: [64, 64]               # paper = SB2 default, ReLU
n_critics: 2
fidelity:
  obs_clip: null                 # SB2 TD3 does not clip
  tf_init: true                  # glorot kernels, zero biases
  critic_action_after_first_layer: false
