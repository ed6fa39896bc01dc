"""Analysis without the pipeline's bookkeeping: what a controller does, and what an arm can do.

* :mod:`.behaviour`: the four behaviours of a final controller (paper section IV.A), used by the
  ``behaviour`` stage and the report;
* :mod:`.probes`: ``python -m armrepro.analysis.probes``, physical probes of an arm (no learning).

Imports nothing: the stages and the report import :mod:`.behaviour` alone.
"""
