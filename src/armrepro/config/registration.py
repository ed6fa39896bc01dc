"""What armrepro registers with Hydra and OmegaConf: the schema node ``base_config`` and the ``--help`` resolvers.

``conf/config.yaml`` lists ``base_config`` first in its defaults, so every composition is typed;
``conf/hydra/help/armrepro.yaml`` calls ``${armrepro.backends:}`` and ``${armrepro.launchers:}``.
Importing ``armrepro.config`` runs this module.
"""

from __future__ import annotations

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from armrepro.config.schema import BACKEND_HELP, CONFIG_MODULE, Backend, Config

cs = ConfigStore.instance()
cs.store(name="base_config", node=Config)


# --- `python -m armrepro --help` (conf/hydra/help/armrepro.yaml) -------------------------------
def backends_help() -> str:
    """One line per training backend, ``name  what it does`` (for the --help text)."""
    width = max(len(b.value) for b in Backend)
    return "\n".join(f"{b.value:<{width}}  {BACKEND_HELP[b]}" for b in Backend)


def launcher_choices() -> str:
    """The launchers of ``conf/hydra/launcher/`` (the ``hydra/launcher`` choices armrepro ships)."""
    import importlib.resources

    folder = importlib.resources.files(CONFIG_MODULE).joinpath("hydra", "launcher")
    names = sorted(f.name.removesuffix(".yaml") for f in folder.iterdir() if f.name.endswith(".yaml"))
    return ", ".join(f"{n} (default)" if n == DEFAULT_LAUNCHER else n for n in names)


#: The launcher of ``-m`` (conf/config.yaml's ``override hydra/launcher``).
DEFAULT_LAUNCHER = "local"

OmegaConf.register_new_resolver("armrepro.backends", backends_help, replace=True)
OmegaConf.register_new_resolver("armrepro.launchers", launcher_choices, replace=True)


__all__ = ["DEFAULT_LAUNCHER", "backends_help", "launcher_choices"]
