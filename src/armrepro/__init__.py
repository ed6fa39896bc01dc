"""armrepro: reproduction of Crowder, Abreu & Kirsch (IEEE TNSRE 2021), HER for a 6-muscle arm.

``import armrepro`` registers the reach task with Gymnasium, so after it
``gymnasium.make("armrepro/ArmReach-v0")`` works (as does rl-zoo3's ``--gym-packages armrepro``,
which imports the package, and ``gymnasium.make("armrepro:armrepro/ArmReach-v0")`` without it).
The registration is light: numpy and gymnasium only; the env (numba kernel) loads at ``make``.
"""

from armrepro.task import ENV_ID  # registers ENV_ID with gymnasium (armrepro/task/__init__.py)
from armrepro.version import __version__

__all__ = ["ENV_ID", "__version__"]
