# README's first run (`make run`): the paper grid at 100 % strength only (conf/sweep/strengths/quick.yaml),
# with fewer seeds and steps, trained with the batched backend (params.yaml), so the whole pipeline
# finishes within five minutes on 2 cores, setup included (docs/timing.md).
# 10 000 steps = 3.3 simulated minutes per run: the report shows every table and figure and the
# start of learning, not the plateau (HER plateaus after 10-20 simulated minutes in this
# project's paper-profile study; that is the paper profile's job). Evaluating every 2 500 steps
# gives a 5-point learning curve; 50 reaches keep each evaluation short; 4 seeds are the fewest
# that still give a spread across seeds.
# Measured times: docs/timing.md and benchmarks/bench_pipeline.py.
name: quick
total_timesteps: 10000
eval_every: 2500
n_eval_reaches: 50
n_seeds: 4
