# The published protocol (paper §II): 100 000 steps x 20 ms, evaluation of 100 reaches every
# 15 000 steps (5 simulated minutes) and at the end, 32 seeds per condition.
name: paper
total_timesteps: 100000
eval_every: 15000
n_eval_reaches: 100
n_seeds: 32
