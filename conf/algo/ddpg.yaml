# SB2 2.10.0 DDPG defaults (docs/algorithms.md#ddpg-and-td3-settings) -> armrepro.rl.algos.SB2DDPG
name: ddpg
random_exploration: 0.3          # paper (SB2 zoo her.yml / OpenAI HER random_eps)
action_noise_std: 0.0            # no action noise (SB2 zoo default; reading action-noise: 0.2)
gamma: 0.99                      # SB2 DDPG default
learning_rate: 1.0e-3            # SB3 arg; overridden per net by actor_lr / critic_lr
actor_lr: 1.0e-4                 # SB2 DDPG default
critic_lr: 1.0e-3                # SB2 DDPG default
buffer_size: 50000               # SB2 default (HER runs use her.buffer_size)
batch_size: 128                  # SB2 DDPG default
tau: 0.001                       # SB2 DDPG default
train_freq: 100                  # SB2 nb_rollout_steps
gradient_steps: 50               # SB2 nb_train_steps
learning_starts: 0               # SB2 DDPG has no warm-up (HER: a reach must end before step 100)
policy_delay: 1                  # DDPG (fixed by SB3 DDPG)
target_policy_noise: 0.0         # DDPG: no target smoothing (fixed by SB3 DDPG)
target_noise_clip: 0.0
net_arch: [64, 64]               # paper = SB2 default, ReLU
n_critics: 1                     # DDPG
fidelity:
  obs_clip: 5.0                  # SB2 DDPG observation_range (-5, 5), applied to raw inputs
  tf_init: true                  # glorot kernels, zero biases, output kernels U(+-3e-3)
  critic_action_after_first_layer: true   # SB2 DDPG critic layout
