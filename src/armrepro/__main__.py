"""``python -m armrepro [overrides]``: train controllers by the paper's protocol (a Hydra job).

    python -m armrepro algo=ddpg her=false strength=0.5 seed=3 profile=quick
    python -m armrepro -m                                   # the grid of the profile's sweep
    python -m armrepro -m algo=ddpg,td3 her=true,false strength=0.5,1.0 'seed=range(0,32)'

Each job trains into ``outputs/runs/<profile>/<backend>[/<variant>]/algo=…/her=…/strength=…/seed=…``
(see ``armrepro.runs.layout``); a finished job with the same config and code is skipped, a crashed
one resumes from its last checkpoint, a stale one (other code) is retrained unless keep_stale=true.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from armrepro.config import CONFIG_NAME, Backend, normalize_overrides, to_config


@hydra.main(version_base="1.3", config_path="pkg://armrepro.conf", config_name=CONFIG_NAME)
def main(cfg: DictConfig) -> float:
    """Hydra entry point: one training job; returns the mean final fraction of successful reaches.

    The config is validated (``to_config``) before anything is written; a rejected value raises
    ``armrepro.config.ConfigError``, which Hydra prints without a traceback (exit status 1).
    """
    from armrepro.runs.driver import condition_configs, train_runs

    c = to_config(cfg)
    multirun = HydraConfig.get().mode == RunMode.MULTIRUN
    progress = c.progress_bar if c.progress_bar is not None else (sys.stderr.isatty() and not multirun)
    if c.backend == Backend.batched:
        if c.seed != 0:
            print(f"[armrepro] backend=batched: seed {c.seed} is trained by the seed=0 job of its condition "
                  f"(profile.n_seeds={c.profile.n_seeds} seeds per batch)", file=sys.stderr)
            return float("nan")
        cfgs = condition_configs(c)
    else:
        cfgs = [c]
    results = train_runs(cfgs, progress=progress)
    return float(sum(r["fraction_success"] for r in results) / len(results))


def cli(argv: Sequence[str] | None = None) -> None:
    """``python -m armrepro [overrides]``: run the Hydra app on ``argv`` (default ``sys.argv[1:]``)."""
    # her=true,false on the command line: Hydra would parse a bare true/false as a bool, but a
    # config-group choice must be a string (see armrepro.config.normalize_overrides)
    sys.argv = [sys.argv[0], *normalize_overrides(sys.argv[1:] if argv is None else argv)]
    _show_schema_warning_once()
    main()


def _show_schema_warning_once() -> None:
    """Show Hydra's schema-matching deprecation warning once, not once per composition (three per sweep).

    conf/hydra/launcher/submitit_local.yaml shadows the submitit plugin's schema node of the same
    name, so each of Hydra's compositions warns from another module; ``warnings``' "once" action
    counts per module, hence a filter on the displayed text.
    """
    show, seen = warnings.showwarning, set()

    def hook(message, category, filename, lineno, file=None, line=None):  # type: ignore[no-untyped-def]
        text = str(message)
        if "is validated against ConfigStore schema" in text:
            if text in seen:
                return
            seen.add(text)
        show(message, category, filename, lineno, file, line)

    warnings.showwarning = hook


if __name__ == "__main__":
    cli()
