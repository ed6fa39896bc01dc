# @package hydra.sweeper.params
# The paper's study: both muscle strengths, 50 % and 100 % of F_max (paper §II.B).
strength: 0.5,1.0
