"""What one job of ``python -m armrepro`` trains: the one rule the CLI, its progress line and ``--plan`` share."""

from __future__ import annotations

from armrepro.config import Backend, Config


def configs_to_train(c: Config, multirun: bool) -> list[Config]:
    """The runs one job trains: its own seed alone, or in a batched sweep the condition's seeds.

    A single run trains the seed it names (``seed=3``: seed 3 alone, K = 1 with the batched backend;
    a seed's result does not depend on the seeds trained beside it). In a ``-m`` sweep with
    ``backend=batched`` the seed=0 job trains seeds 0 .. profile.n_seeds-1 together and the other
    seeds' jobs train nothing (empty list); with ``sb3`` every job trains its own seed.
    """
    from armrepro.runs.driver import condition_configs

    if c.backend == Backend.batched and multirun:
        return condition_configs(c) if c.seed == 0 else []
    return [c]


__all__ = ["configs_to_train"]
