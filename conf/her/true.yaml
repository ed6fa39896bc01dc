# HER as the paper ran it with SB2 2.10.0 (rl-spec §1.4, §3.2, §4)
enabled: true
sb2_compat: true                 # armrepro.rl.her.SB2HerReplayBuffer: virtual dones 0, future never s_T
n_sampled_goal: 4                # paper
goal_selection_strategy: future  # paper
copy_info_dict: true             # needed to relabel with the activation penalty (rl-spec §2.2)
relabel_penalty: true            # paper's reward; false = SB2 2.10.0 behaviour (info=None: no penalty)
handle_timeout_termination: false  # SB2: every episode end is terminal
buffer_size: 10000               # = 50000 / (1 + n_sampled_goal): SB2 HER real-transition capacity
