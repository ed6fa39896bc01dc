"""Hydra configs, shipped as package ``armrepro.conf`` (``pkg://armrepro.conf``, so an installed wheel and DVC find them).

Importing this package registers the typed schemas (``armrepro.config``) in Hydra's ConfigStore.
"""

from armrepro import config as _schemas  # noqa: F401  registers the ConfigStore nodes
