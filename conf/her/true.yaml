# HER as the paper ran it with SB2 2.10.0 (docs/algorithms.md#her)
enabled: true
sb2_compat: true                 # armrepro.rl.her.SB2HerReplayBuffer: virtual dones 0, future never s_T
n_sampled_goal: 4                # paper
goal_selection_strategy: future  # paper
copy_info_dict: true             # stores each step's info (the env's compute_reward requires the key)
# The paper ran stable-baselines 2.10.0 (§II.C.6), whose HER called compute_reward(goal, ag, None):
# relabelled rewards had NO activation penalty (fixed only in 2.10.1; docs/fidelity.md). false reproduces
# that; true = the reward as the paper's text defines it, also for relabelled transitions.
# Measured (paper profile, strength 1.0): with true, DDPG-HER collapsed to zero excitation in 2/2
# seeds (final success 0.01, 0.01); with false it reached 1.00 in 2/2 seeds. See docs/fidelity.md.
relabel_penalty: false
handle_timeout_termination: false  # SB2: every episode end is terminal
buffer_size: 10000               # = 50000 / (1 + n_sampled_goal): SB2 HER real-transition capacity
