"""Where armrepro writes by default, relative to the working directory: the outputs root and the runs tree in it.

Every default path of the study derives from these names: the training config's ``out_root``
(``armrepro.config.Config``: ``outputs/runs/<profile>``), the stages' tables
(``armrepro.publish.tables``), the runs tree a run directory lies in (``armrepro.runs.layout``) and the
tools that mirror a run's path beside it (``outputs/exports``, ``outputs/replays``). ``dvc.yaml`` spells
the same paths out (DVC reads no Python); ``tests/test_single_sources.py`` checks that they agree.
"""

from __future__ import annotations

#: The outputs root: the stages' tables, the runs tree and the derived files are all below it.
OUTPUTS_ROOT = "outputs"
#: The runs tree's directory in the outputs root (one ``<profile>/<backend>[/<variant>]`` tree of runs below it).
RUNS_DIR = "runs"
#: The runs tree: ``outputs/runs``.
RUNS_ROOT = f"{OUTPUTS_ROOT}/{RUNS_DIR}"

__all__ = ["OUTPUTS_ROOT", "RUNS_DIR", "RUNS_ROOT"]
