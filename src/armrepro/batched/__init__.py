"""Batched training backend: the K seeds of one condition trained together as stacked tensors.

* :mod:`armrepro.batched.nets` -- stacked actors / critics (``baddbmm``), TF init, SB3 weight copy.
* :mod:`armrepro.batched.update` -- one batched TD3 / DDPG update with stacked Adam.
* :mod:`armrepro.batched.buffer` -- K replay buffers with SB3/SB2-compat HER relabelling.
* :mod:`armrepro.batched.envs` -- K arms stepped with one kernel call per control step.
* :mod:`armrepro.batched.train` -- ``train_condition``: the SB3 run loop for K seeds at once.

Heavy imports (torch, numba) happen in the submodules, not here.
"""
