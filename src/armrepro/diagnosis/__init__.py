"""Why DDPG-HER fails in some seeds: measurements on finished runs' end-of-training state (issue 34).

``numerics`` (numpy only), ``rundata`` (either backend's run directory, never unpickled), ``measure`` (one run's
row), ``drive`` (the final actor on the rigid and the clamp arm), ``write`` (tables, summary, figure), ``facts``
(the published numbers docs quote); ``python -m armrepro.diagnosis RUN_DIR... --out DIR``.
"""
