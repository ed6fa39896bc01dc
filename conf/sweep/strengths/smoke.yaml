# @package hydra.sweeper.params
# The smoke study (tests): both strengths of the paper's study, so every table has both columns.
strength: 0.5,1.0
