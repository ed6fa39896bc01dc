"""``python -m armrepro [overrides]``: train one controller by the paper's protocol (a Hydra job).

    python -m armrepro algo=ddpg her=false strength=0.5 seed=3 profile=quick
    python -m armrepro -m                                   # the grid of the profile's sweep
    python -m armrepro -m algo=ddpg,td3 her=true,false strength=0.5,1.0 'seed=range(0,32)'

Each job trains into ``outputs/runs/algo=…/her=…/strength=…/seed=…`` (see ``armrepro.runs.layout``);
a finished job with the same config is skipped, a crashed one resumes from its last checkpoint.
"""

from __future__ import annotations

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from armrepro.config import CONFIG_NAME, Backend, Config, to_config


@hydra.main(version_base="1.3", config_path="pkg://armrepro.conf", config_name=CONFIG_NAME)
def main(cfg: DictConfig) -> float:
    """Hydra entry point: one training run; returns its final fraction of successful reaches."""
    from armrepro.runs import layout
    from armrepro.runs.train import run_key, train_run

    c = to_config(cfg)
    multirun = HydraConfig.get().mode == RunMode.MULTIRUN
    progress = c.progress_bar if c.progress_bar is not None else (sys.stderr.isatty() and not multirun)
    if c.backend == Backend.batched:
        return _batched(c, progress)
    result = train_run(c, layout.run_dir(c.out_root, run_key(c)), progress=progress)
    return float(result["fraction_success"])


def _batched(c: Config, progress: bool) -> float:
    """backend=batched: the seed=0 job of a condition trains its profile.n_seeds seeds together."""
    from armrepro.batched.train import condition_runs, train_condition

    if c.seed != 0:
        print(f"[armrepro] backend=batched: seed {c.seed} is trained by the seed=0 job of its condition "
              f"(profile.n_seeds={c.profile.n_seeds} seeds per batch)", file=sys.stderr)
        return float("nan")
    results = train_condition(*condition_runs(c), progress=progress)
    return float(sum(r["fraction_success"] for r in results) / len(results))


if __name__ == "__main__":
    from armrepro.config import normalize_overrides

    # her=true,false on the command line: Hydra would parse a bare true/false as a bool, but a
    # config-group choice must be a string (see armrepro.config.normalize_overrides)
    sys.argv = [sys.argv[0], *normalize_overrides(sys.argv[1:])]
    main()
