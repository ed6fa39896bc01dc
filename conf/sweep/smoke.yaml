# @package hydra.sweeper.params
# Grid of `python -m armrepro -m` (profile=smoke selects this file by default). A CLI value replaces
# one axis, e.g. `-m seed=5 algo=td3`. The seed count comes from profile.n_seeds.
algo: ddpg,td3
# quoted: Hydra parses a bare true/false as a bool, and a config-group choice must be a string
her: '"true","false"'
strength: 0.5,1.0
seed: range(0,${profile.n_seeds})
