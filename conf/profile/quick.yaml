# README's first run: the paper grid with fewer seeds and steps.
# 20 000 steps (~6.7 simulated minutes) costs ~1-1.5 min per run on one core (rl-spec §5.3:
# ~300-550 steps/s incl. training; the arm simulates ~3 000 steps/s), so the 32-run grid
# (2 algos x 2 HER x 2 strengths x 4 seeds) takes ~20 min on 2 cores. Evaluating every 5 000 steps
# gives a 4-point learning curve; 50 reaches keep each evaluation ~1 s; 4 seeds are the fewest
# that still give a spread across seeds.
name: quick
total_timesteps: 20000
eval_every: 5000
n_eval_reaches: 50
n_seeds: 4
