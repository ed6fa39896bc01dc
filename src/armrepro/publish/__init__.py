"""Results publishing: the stage tables, a readings study joined from several stage runs, and ``make publish``.

* :mod:`.tables`: the data contract of the tables the pipeline stages write (their paths and columns);
* :mod:`.study_join`: one readings study's published tables from several stage runs, joined row by row;
* :mod:`.publish`: ``python -m armrepro.publish``, a finished study's report, figures and small tables
  into ``results/<profile>/``, stamped.

Imports nothing: the stages import :mod:`.tables` alone (their DVC deps list that file, not this folder).
"""
