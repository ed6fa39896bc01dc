"""``make demo``: the arm reaching without training.

* :mod:`.demo`: ``python -m armrepro.demo``, reaches by a fixed controller (or random excitations);
* :mod:`.joint_controller`: the fixed joint-space controller (a reference, also used by the probes and tests).

Imports nothing.
"""
