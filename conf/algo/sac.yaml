# SAC: stable-baselines3's SAC defaults, and rl-zoo3's HER recipe for SAC where it sets a value -> armrepro.rl.algos.SB2SAC
# Not part of the paper (which trains DDPG and TD3): the proof that an algorithm plugs in (docs/extending.md).
# Sources of the values:
#   [SB3] stable_baselines3.SAC.__init__ defaults (stable-baselines3 2.9.2, sac/sac.py)
#   [zoo] rl-baselines3-zoo hyperparams/sac.yml, "HER Robotics GoalEnvs", FetchReach-v1 (MultiInputPolicy,
#         HerReplayBuffer with goal_selection_strategy future and n_sampled_goal 4; github.com/DLR-RM/rl-baselines3-zoo,
#         commit c94924e). Its HER settings are the her group's here (conf/her/true.yaml: future, 4 goals), and its
#         normalize: True (a VecNormalize wrapper) is not used: no algorithm of this study normalises its inputs.
name: sac
random_exploration: 0.0          # [SB3] SAC has no SB2-style random exploration: its policy is stochastic
action_noise_std: 0.0            # [SB3] action_noise=None
gamma: 0.95                      # [zoo] (SB3: 0.99)
learning_rate: 1.0e-3            # [zoo] actor, critics and entropy coefficient (SB3: 3e-4)
buffer_size: 1000000             # [zoo] = [SB3] 1e6 real transitions without HER (HER runs: her.buffer_size)
batch_size: 256                  # [zoo] = [SB3]
tau: 0.005                       # [SB3] (the zoo recipe keeps it)
train_freq: 1                    # [SB3] one env step per rollout
gradient_steps: 1                # [SB3] one gradient step per env step
learning_starts: 1000            # [zoo] uniform random actions for the first 1000 steps (SB3: 100)
net_arch: [64, 64]               # [zoo] policy_kwargs net_arch=[64, 64] (SB3: [256, 256]); ReLU = [SB3]
n_critics: 2                     # [SB3] clipped double Q
kwargs:                          # SAC's own keyword arguments (armrepro.algorithms: own_kwargs of the sac row)
  ent_coef: auto                 # [zoo] = [SB3] entropy coefficient learned, starting at 1
  target_update_interval: 1      # [SB3] target critics updated every gradient step
  target_entropy: auto           # [SB3] -dim(action) = -6
fidelity:                        # none of SB2's architecture details: SB3's own networks
  obs_clip: null                 # [SB3] no input clip
  tf_init: false                 # [SB3] torch's default initialisation
  critic_action_after_first_layer: false   # [SB3] the action enters the critics at the input
