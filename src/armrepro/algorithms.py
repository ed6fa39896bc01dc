"""The algorithm registry: one row per algorithm, read by the config, training, the backends and the report.

Adding an algorithm (e.g. SAC) means: a row here, its hyperparameters in ``conf/algo/<name>.yaml``
and its stable-baselines3 class in ``armrepro.rl.algos`` (docs/extending.md). The settings every
algorithm has are ``armrepro.config.AlgoConf``'s fields; those only some have are optional there
(e.g. TD3's ``policy_delay``, named by the row's :attr:`Algorithm.sb3_kwargs`), and keyword arguments
no other algorithm takes go under ``algo.kwargs`` in its YAML, named by :attr:`Algorithm.own_kwargs`.
``backend=batched`` accepts only the rows with ``batched=True`` and says so at composition for the others.

Keep this module free of heavy imports: the config schema builds its ``AlgoName`` enum from it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Algorithm:
    """One off-policy algorithm the study can train."""

    name: str  # config choice (``algo=<name>``) and run-directory value
    sb3_class: str  # attribute of ``armrepro.rl.algos`` that implements it with stable-baselines3
    batched: bool  # implemented by the batched backend (``armrepro.batched``)
    label: str  # label in tables and figures; "-HER" is appended for runs with HER
    color: str  # figure colour without HER (matplotlib colour)
    her_color: str  # figure colour with HER
    #: optional ``AlgoConf`` fields it takes, passed to the SB3 class as keyword arguments of the same
    #: name on top of the ones every algorithm takes (``armrepro.rl.build.model_kwargs``); the config
    #: requires them to be set for this algorithm
    sb3_kwargs: tuple[str, ...] = ()
    #: the entries of ``algo.kwargs`` it takes (keyword arguments of its SB3 class that no ``AlgoConf``
    #: field holds): its YAML sets exactly these, and they are passed as they are
    own_kwargs: tuple[str, ...] = ()
    #: SB2 DDPG's initialisation of the actor's and critics' output kernels, U(+-3e-3), under
    #: ``algo.fidelity.tf_init`` (``armrepro.rl.policies.TF_OUTPUT_INIT``)
    tf_output_init: bool = False


#: Every algorithm, in the order of the paper's tables (colours: the paper's Figs 3-7).
ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("ddpg", "SB2DDPG", batched=True, label="DDPG", color="#2ca02c", her_color="#ff7f0e",
                  tf_output_init=True),
        Algorithm("td3", "SB2TD3", batched=True, label="TD3", color="#1f77b4", her_color="#d62728",
                  sb3_kwargs=("policy_delay", "target_policy_noise", "target_noise_clip")),
        # not the paper's: SB3's SAC, trained with backend=sb3 only (conf/algo/sac.yaml)
        Algorithm("sac", "SB2SAC", batched=False, label="SAC", color="#bcbd22", her_color="#7f7f7f",
                  own_kwargs=("ent_coef", "target_update_interval", "target_entropy")),
    )
}


def get(name: str) -> Algorithm:
    """The registry row of ``name``; ValueError naming the known algorithms otherwise."""
    try:
        return ALGORITHMS[str(name)]
    except KeyError:
        raise ValueError(f"unknown algorithm {name!r}; known: {sorted(ALGORITHMS)}") from None


def condition_label(algo: str, her: bool) -> str:
    """Label of a condition as in the paper: DDPG, DDPG-HER, TD3, TD3-HER."""
    return get(algo).label + ("-HER" if her else "")


def condition_colors() -> dict[str, str]:
    """{condition label: figure colour} of every algorithm with and without HER."""
    out: dict[str, str] = {}
    for a in ALGORITHMS.values():
        out[condition_label(a.name, False)] = a.color
        out[condition_label(a.name, True)] = a.her_color
    return out


def kwarg_names() -> list[str]:
    """Every ``algo.kwargs`` entry some algorithm takes (``algo.kwargs.<name>`` is a key of the config), sorted."""
    return sorted({n for a in ALGORITHMS.values() for n in a.own_kwargs})


def batched_names() -> list[str]:
    """Names of the algorithms the batched backend implements."""
    return [a.name for a in ALGORITHMS.values() if a.batched]


__all__ = ["ALGORITHMS", "Algorithm", "batched_names", "condition_colors", "condition_label", "get", "kwarg_names"]
