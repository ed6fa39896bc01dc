"""Using a trained controller: export to ONNX, replay, the animated GIF, and naming a run on a command line.

* :mod:`.export`: ``python -m armrepro.controllers.export``, the deterministic actor as ONNX;
* :mod:`.replay`: ``python -m armrepro.controllers.replay``, N reaches: MCAP log, GIF and a table;
* :mod:`.animation`: ``python -m armrepro.controllers.animation``, a GIF of any reach log;
* :mod:`.named_run`: a run named by its directory or by its fields (the run options of export and replay);
* :mod:`.output_guard`: where export and replay may write (no symlinks, no overwrite without ``--force``).

Imports nothing, so each command loads only what it uses.
"""
