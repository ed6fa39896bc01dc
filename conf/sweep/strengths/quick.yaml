# @package hydra.sweeper.params
# The quick study (`make run`, the first report in five minutes): 100 % strength only, which halves
# its training and stages. At 100 % the quick budget already shows TD3-HER's curve above TD3's.
# The paper's two strengths on the quick budget: `python -m armrepro -m strength=0.5,1.0`, or give
# this file the paper's line (`strength: 0.5,1.0`) for `dvc repro` too.
strength: 1.0
