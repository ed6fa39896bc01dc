# @package hydra.sweeper.params
# Grid of `python -m armrepro -m`, the same for every profile: 2 algos x 2 HER x 2 strengths x
# profile.n_seeds seeds (paper 256 runs, quick 32, smoke 16). A CLI value replaces one axis,
# e.g. `-m seed=5 algo=td3`.
algo: ddpg,td3
# quoted: Hydra parses a bare true/false as a bool, and a config-group choice must be a string
her: '"true","false"'
strength: 0.5,1.0
seed: range(0,${profile.n_seeds})
