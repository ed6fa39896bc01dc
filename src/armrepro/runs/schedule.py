"""When a run is evaluated and on which targets: the evaluation schedule and the evaluation seed."""

from __future__ import annotations

import numpy as np


def eval_points(total: int, every: int) -> list[int]:
    """Env steps at which the controller is evaluated: 0, every ``every`` steps, and ``total``."""
    pts = list(range(0, total, every))
    return pts + [total]


def eval_seed(seed: int) -> int:
    """Seed of the evaluation env, independent of the training streams of the same seed."""
    return int(np.random.SeedSequence([seed, 0xE7A1]).generate_state(1)[0])


__all__ = ["eval_points", "eval_seed"]
