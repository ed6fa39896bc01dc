# No HER: SB3 DictReplayBuffer on the same Dict observation (same network inputs as with HER).
# Every key of HerConf is set here; the ones marked "unused" only matter with enabled: true
# (same values as her/true.yaml, so switching HER on changes nothing else).
enabled: false
sb2_compat: true                 # unused without HER
n_sampled_goal: 4                # unused without HER
goal_selection_strategy: future  # unused without HER
copy_info_dict: true             # unused without HER
relabel_penalty: false           # unused without HER
handle_timeout_termination: false  # SB2: every episode end is terminal
buffer_size: null                # use algo.buffer_size (50000)
