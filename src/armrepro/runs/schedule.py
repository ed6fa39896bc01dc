"""When a run is evaluated and on which targets (the evaluation schedule and seed), and what a run costs.

The cost estimate orders a sweep's queue (longest first, ``conf/sweep/grid.yaml``); the measured
costs are in ``benchmarks/bench_pipeline.py``.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from armrepro.config import Config


def eval_points(total: int, every: int) -> list[int]:
    """Env steps at which the controller is evaluated: 0, every ``every`` steps, and ``total``."""
    pts = list(range(0, total, every))
    return pts + [total]


def eval_seed(seed: int) -> int:
    """Seed of the evaluation env, independent of the training streams of the same seed."""
    return int(np.random.SeedSequence([seed, 0xE7A1]).generate_state(1)[0])


def mlp_flops(sizes: list[int]) -> float:
    """Matrix-product FLOP of one sample's forward pass through dense layers ``sizes[0] -> sizes[1] -> ...`` (2 per weight)."""
    return 2.0 * sum(i * o for i, o in itertools.pairwise(sizes))


def update_matmul_flop(cfg: Config) -> float:
    """Matrix-product FLOP of one gradient step of one run (forward + backward ~ 3x forward).

    Per step: target actor and target critics forward, critics forward and backward; every
    ``policy_delay``-th step (every step for an algorithm without one, e.g. SAC) the actor forward
    and backward through the first critic. An estimate for ordering a sweep's queue (DDPG / TD3 measured).
    """
    from armrepro.batched.nets import ACT_DIM, OBS_DIM  # the networks' input and output widths

    a = cfg.algo
    arch = [int(n) for n in a.net_arch]
    actor = mlp_flops([OBS_DIM, *arch, ACT_DIM])
    if a.fidelity.critic_action_after_first_layer:
        critic = mlp_flops([OBS_DIM, arch[0]]) + mlp_flops([arch[0] + ACT_DIM, *arch[1:], 1])
    else:
        critic = mlp_flops([OBS_DIM + ACT_DIM, *arch, 1])
    n_c, delay = int(a.n_critics), max(1, int(a.policy_delay or 1))
    per_sample = actor + n_c * critic + 3 * n_c * critic + (3 * actor + 2 * critic) / delay
    return float(a.batch_size) * per_sample


def training_cost(cfg: Config) -> float:
    """Estimated matmul FLOP of training one run (gradient steps x :func:`update_matmul_flop`)."""
    a = cfg.algo
    updates = int(cfg.profile.total_timesteps) / int(a.train_freq) * int(a.gradient_steps)
    return updates * update_matmul_flop(cfg)


def job_cost(cfg: Config) -> float:
    """Estimated cost of one sweep job: one run (sb3), a condition's seeds (batched seed 0), or nothing (batched seed > 0)."""
    from armrepro.config import Backend

    if cfg.backend == Backend.batched:
        return training_cost(cfg) * int(cfg.profile.n_seeds) if int(cfg.seed) == 0 else 0.0
    return training_cost(cfg)


__all__ = ["eval_points", "eval_seed", "job_cost", "mlp_flops", "training_cost", "update_matmul_flop"]
