# No HER: SB3 DictReplayBuffer on the same Dict observation (same network inputs as with HER)
enabled: false
handle_timeout_termination: false  # SB2: every episode end is terminal
buffer_size: null                # use algo.buffer_size (50000)
