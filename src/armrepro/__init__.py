"""armrepro: reproduction of Crowder, Abreu & Kirsch (IEEE TNSRE 2021), HER for a 6-muscle arm."""

from armrepro.version import __version__

__all__ = ["__version__"]
