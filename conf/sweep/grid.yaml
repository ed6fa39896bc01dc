# @package hydra.sweeper.params
# Grid of `python -m armrepro -m`, the same for every profile: 2 algos x 2 HER x 2 strengths x
# profile.n_seeds seeds (paper 256 runs, quick 32, smoke 16). A CLI value replaces one axis,
# e.g. `-m seed=5 algo=td3`.
# Order = the queue: Hydra's sweeper varies the first key slowest, and the launcher hands the jobs
# to the cores in that order, one at a time (conf/hydra/launcher/local.yaml: batch_size 1). So the
# longest conditions go first and no core idles at the end: TD3 (one gradient step per env step,
# twin critics: ~2x the matmul work, armrepro.runs.schedule.job_cost) before DDPG (one per two
# steps, one critic). The two strengths of a condition cost the same and are adjacent, so the
# two cores run them side by side (benchmarks/bench_pipeline.py measures each condition).
algo: td3,ddpg
# quoted: Hydra parses a bare true/false as a bool, and a config-group choice must be a string
her: '"false","true"'
strength: 0.5,1.0
seed: range(0,${profile.n_seeds})
