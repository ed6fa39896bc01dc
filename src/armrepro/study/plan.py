"""``python -m armrepro --plan [-m] [overrides]``: the runs a command would train and their estimated cost, without
training; and the plan.json a sweep writes before it trains (:func:`write_sweep_plan`, ``--write-plan``).

The jobs come from the one expansion of a sweep (:func:`armrepro.study.sweep.split_jobs`, over the grid of
``conf/sweep/grid.yaml``, ``conf/sweep/strengths/<profile>.yaml`` and the command line), and each job's runs,
state and cost from the same plan the sweep's progress line uses (:func:`armrepro.runs.progress.plan_jobs`):
what it prints is what the sweep would do (a batched job trains its condition's seeds together; finished runs
are skipped).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from armrepro.study.sweep import hydra_flags, split_jobs


def job_overrides(args: Sequence[str]) -> tuple[list[list[str]], str, int, bool]:
    """(the jobs' override lists, the backend, the launcher's worker count, whether it is a ``-m`` sweep) of the
    command line ``args``."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    from armrepro.config import CONFIG_MODULE, CONFIG_NAME, VERSION_BASE, normalize_overrides

    a = hydra_flags(args)
    overrides = normalize_overrides(a.overrides)
    parsed = OverridesParser.create().parse_overrides(overrides)
    fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
    GlobalHydra.instance().clear()
    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        cfg = compose(CONFIG_NAME, overrides=fixed, return_hydra_config=True)
    backend = str(cfg.backend)
    if not a.multirun:
        return [[o for o in overrides if not o.startswith("hydra")]], backend, 1, False
    workers = int(OmegaConf.select(cfg, "hydra.launcher.n_jobs", default=1) or 1)
    params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True) or {}
    jobs = split_jobs([f"{k}={v}" for k, v in params.items()] + overrides)  # type: ignore[union-attr]
    keep = [[o for o in job if not o.split("=", 1)[0].lstrip("+~").startswith("hydra")] for job in jobs]
    return keep, backend, workers, True


def write_sweep_plan(args: Sequence[str]) -> Path:
    """Write the study plan of the ``-m`` sweep ``args`` (``armrepro.study.expand.build_plan``, then
    ``armrepro.study.store.write_plan``: atomically, beside the runs); returns its path.

    ValueError when ``args`` is not a sweep of one profile, backend and out_root; ``ConfigError``
    when a job's config is one training rejects.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from armrepro.config import normalize_overrides
    from armrepro.study.expand import PLACE_KEYS, build_plan
    from armrepro.study.store import write_plan

    a = hydra_flags(args)
    if not a.multirun:
        raise ValueError("a plan is a sweep's: add -m")
    overrides = normalize_overrides(a.overrides)
    swept = sorted({o.get_key_element() for o in OverridesParser.create().parse_overrides(overrides)
                    if o.is_sweep_override()} & set(PLACE_KEYS))
    if swept:
        raise ValueError(f"the sweep spans several studies ({', '.join(swept)} swept): a plan is of one")
    return write_plan(build_plan(None, overrides))


def show(args: Sequence[str], stream: TextIO = sys.stdout) -> int:
    """Print the plan of ``args`` (one line per job that trains, then the totals and the estimate); exit status."""
    from armrepro.runs.progress import estimate_seconds, format_duration, plan_jobs

    jobs, backend, workers, multirun = job_overrides(args)
    plans = plan_jobs(jobs, multirun=multirun)
    n_runs = sum(len(p.run_dirs) for p in plans)
    n_done = sum(sum(p.skipped) for p in plans)
    for p in plans:
        if not p.run_dirs:
            continue
        todo = len(p.run_dirs) - sum(p.skipped)
        resumed = sum(1 for s, k in zip(p.steps0, p.skipped) if s and not k)
        state = f"{todo} to train" + (f" ({resumed} resuming)" if resumed else "") if todo else "all finished"
        print(f"#{p.num:<3} {p.label:<26} {len(p.run_dirs):>3} runs x {p.total_steps} steps: {state}", file=stream)
    est = estimate_seconds([p.pending_cost() for p in plans], backend, workers)
    print(f"plan: {len(jobs)} jobs, {n_runs} runs ({n_done} finished, {n_runs - n_done} to train), backend "
          f"{backend}, {workers} worker(s); estimated {format_duration(est)} (prior cost model, "
          "armrepro.runs.progress.PRIOR_COST_MODEL)", file=stream)
    return 0


__all__ = ["job_overrides", "show", "write_sweep_plan"]
