"""Checks of a run's config and command line beyond ``armrepro.config.validate``, before anything is written.

``armrepro.config`` is part of every run's code fingerprint (``armrepro.runs.identity``): a change of
it marks every trained run stale. The checks added since the published runs live here instead, and
the entry points call them next to ``validate``:

* :mod:`.bounds`: the upper bounds (strength, rewards, learning rates, anthropometry, ...);
* :mod:`.sweep`: the size of a ``-m`` sweep, computed without expanding it;
* :mod:`.readings`: readings (``conf/reading/``) that set the same key to different values;
* :mod:`.command_line`: a key given twice on the command line;
* :mod:`.paths`: an ``out_root`` that is a file.

Light: no torch here (the entry point imports it before Hydra runs).
"""

from __future__ import annotations

from armrepro.validation.bounds import check_bounds
from armrepro.validation.command_line import check_duplicate_keys
from armrepro.validation.readings import check_readings
from armrepro.validation.sweep import check_sweep

__all__ = ["check_bounds", "check_duplicate_keys", "check_readings", "check_sweep"]
