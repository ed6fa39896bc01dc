"""Hydra configs, shipped as package ``armrepro.conf`` (``pkg://armrepro.conf``; pipeline-conventions §1.1).

Importing this package registers the typed schemas (``armrepro.config``) in Hydra's ConfigStore.
"""

from armrepro import config as _schemas  # noqa: F401  registers the ConfigStore nodes
