# @package hydra.sweeper.params
# Grid of `python -m armrepro -m`: 2 algos x 2 HER x the profile's strengths x profile.n_seeds seeds
# (paper 2 strengths x 32 seeds = 256 runs, quick 1 x 4 = 16, smoke 2 x 2 = 16). The strength axis is
# the profile's own, conf/sweep/strengths/<profile>.yaml (config.yaml's defaults list adds it after
# this file). A CLI value replaces one axis, e.g. `-m seed=5 algo=td3` or `-m strength=0.5,1.0`.
# Order = the queue: Hydra's sweeper varies the first key slowest, and the launcher hands the jobs
# to the cores in that order, one at a time (conf/hydra/launcher/local.yaml: batch_size 1). So the
# longest conditions go first and no core idles at the end: TD3 (one gradient step per env step,
# twin critics: ~2x the matmul work, armrepro.runs.schedule.job_cost) before DDPG (one per two
# steps, one critic). The strengths of a condition cost the same and are adjacent (the strength
# axis varies fastest), so the two cores run them side by side (benchmarks/bench_pipeline.py
# measures each condition).
algo: td3,ddpg
# quoted: Hydra parses a bare true/false as a bool, and a config-group choice must be a string
her: '"false","true"'
seed: range(0,${profile.n_seeds})
