# Seconds per run, every code path: 400 steps = 8 reaches (HER needs finished reaches), training
# phases for both algorithms (DDPG from step 100, TD3 from step 200), two periodic evaluations
# (the second one coincides with the end), 2 seeds so seed aggregation runs.
name: smoke
total_timesteps: 400
eval_every: 200
n_eval_reaches: 3
n_seeds: 2
