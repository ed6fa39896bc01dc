"""Batched training backend: the K seeds of one condition trained together as stacked tensors.

* :mod:`armrepro.batched.nets` -- stacked actors / critics (``baddbmm``), TF init, SB3 weight copy.
* :mod:`armrepro.batched.update` -- one batched TD3 / DDPG update with stacked Adam.
* :mod:`armrepro.batched.buffer` -- K replay buffers with SB3/SB2-compat HER relabelling.
* :mod:`armrepro.batched.envs` -- K arms stepped with one kernel call per control step.
* :mod:`armrepro.batched.trainer` -- ``BatchedTrainer``: the SB3 training loop for K seeds at once
  (the run driver, ``armrepro.runs.driver``, runs it).

Heavy imports (torch, numba) happen in the submodules, not here.
"""
