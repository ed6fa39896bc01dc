"""``python -m armrepro [overrides]``: train controllers by the paper's protocol (a Hydra job).

    python -m armrepro --help                               # the groups, their choices, examples
    python -m armrepro algo=ddpg her=false strength=0.5 seed=3   # one run: quick profile, batched backend
    python -m armrepro profile=paper                        # the published budget
    python -m armrepro -m                                   # the grid of the profile's sweep
    python -m armrepro -m algo=td3,ddpg her=true,false strength=0.5,1.0
    python -m armrepro backend=sb3 seed=3                   # stable-baselines3, the reference implementation

Each job trains into ``outputs/runs/<profile>/<backend>[/<variant>]/algo=…/her=…/strength=…/seed=…``
(see ``armrepro.runs.layout``); a finished job with the same config and code is skipped, a crashed
one resumes from its last checkpoint, a stale one (other code) is retrained unless keep_stale=true.
A sweep (``-m``) first writes its plan, every run it asks for with its config, directory and job, to
``<out_root>/<backend>/plan.json`` (``plans/<digest>.json`` for a sweep with other overrides;
``armrepro.study``), which the stages read; ``--write-plan`` writes it and trains nothing.
Each run is locked while a job trains it (``armrepro.runs.locked``): a run another process holds is
skipped and said so, and the command exits with status 3 (:data:`HELD_ELSEWHERE`) when such a run is
still unfinished at its end.
An unknown key or choice, or a value outside its range, ends with one ``error: ...`` line and exit
status 1 before anything is written (:func:`precheck`).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from armrepro.config import CONFIG_NAME, Backend, Config, normalize_overrides, to_config
from armrepro.validation import check_bounds
from armrepro.runs.jobs import configs_to_train
from armrepro.study.sweep import hydra_flags

#: exit status of a command that left runs to another process which had not finished them at its end
HELD_ELSEWHERE = 3


@hydra.main(version_base="1.3", config_path="pkg://armrepro.conf", config_name=CONFIG_NAME)
def main(cfg: DictConfig) -> float:
    """Hydra entry point: one training job; returns the mean final fraction of successful reaches.

    The config is validated (``to_config``, then the upper bounds of ``armrepro.validation``) before
    anything is written; a rejected value raises
    ``armrepro.config.ConfigError``, which Hydra prints without a traceback (exit status 1); a
    single run has been checked by :func:`precheck` already, a sweep's jobs are checked here.
    What it trains: :func:`configs_to_train`. Runs another process holds are skipped
    (``armrepro.runs.locked``); NaN when nothing was trained or skipped as done.
    """
    from armrepro.runs.locked import train_locked
    from armrepro.runs.progress import note_elsewhere

    c = check_bounds(to_config(cfg))
    multirun = HydraConfig.get().mode == RunMode.MULTIRUN
    progress = c.progress_bar if c.progress_bar is not None else (sys.stderr.isatty() and not multirun)
    cfgs = configs_to_train(c, multirun)
    if not cfgs:
        print(f"[armrepro] backend=batched: seed {c.seed} is trained by the seed=0 job of its condition "
              f"(profile.n_seeds={c.profile.n_seeds} seeds per batch)", file=sys.stderr)
        return float("nan")
    results, elsewhere = train_locked(cfgs, progress=progress)
    note_elsewhere(elsewhere)
    if not results:
        return float("nan")
    return float(sum(r["fraction_success"] for r in results) / len(results))


def check_command_line(overrides: Sequence[str]) -> None:
    """Raise ConfigError for a key given twice or readings that conflict (``armrepro.validation``)."""
    from armrepro.validation import check_duplicate_keys, check_readings

    check_duplicate_keys(overrides)
    check_readings(overrides)


#: ``python -m armrepro --plan [-m] [overrides]``: print the runs and the estimated cost, train nothing
PLAN_FLAG = "--plan"
#: ``python -m armrepro --write-plan -m [overrides]``: write the sweep's plan.json (as every sweep does), train nothing
WRITE_PLAN_FLAG = "--write-plan"


def precheck(args: Sequence[str]) -> str | None:
    """The one-line error for ``args`` (Hydra flags and overrides) that would fail, or None.

    Before Hydra runs (so nothing is written): an unknown key or group choice gets the closest
    valid one (``armrepro.cli.overrides.check_overrides``), in a sweep (``-m``) too, as do a key given
    twice and readings that conflict; a sweep is counted (no run, or too many: ``armrepro.validation.
    sweep``); a single run is also composed and validated (``armrepro.config.compose_config`` and
    ``armrepro.validation.check_bounds``). Flags that are not a
    training run (``--help``, ``--cfg``, ``--info``, another config) are left to Hydra.
    """
    from armrepro.cli.overrides import check_overrides, check_sweep_seeds, override_problem
    from armrepro.config import ConfigError
    from armrepro.validation.sweep import check_sweep, check_sweep_values

    try:
        with contextlib.redirect_stderr(io.StringIO()):
            a = hydra_flags(args)
    except SystemExit:  # a flag Hydra cannot parse: Hydra says so itself
        return None
    not_a_run = ("help", "hydra_help", "shell_completion", "config_path", "config_name", "config_dir",
                 "experimental_rerun")
    if any(getattr(a, name, None) for name in not_a_run):
        return None
    if a.multirun or a.cfg is not None or a.info is not None:
        try:  # a sweep cannot be composed as one config: check its keys, group choices and seeds
            check_overrides(a.overrides)
            check_command_line(a.overrides)
            if a.multirun:
                check_sweep(a.overrides)  # its size first: the seeds below are listed
                check_sweep_seeds(a.overrides)
                check_sweep_values(a.overrides)
        except ConfigError as err:
            return str(err)
        return None
    # Hydra reports its own composition errors (a wrong type, ...) with their context
    return override_problem(a.overrides, hydra_errors=False)


def cli(argv: Sequence[str] | None = None) -> None:
    """``python -m armrepro [overrides]``: run the Hydra app on ``argv`` (default ``sys.argv[1:]``).

    A user error found before the run (see :func:`precheck`) ends with one ``error: ...`` line on
    stderr and exit status 1; runs left to another process and unfinished at the end, with status 3.
    """
    from armrepro.runs.progress import reset_elsewhere, unfinished_elsewhere

    # her=true,false on the command line: Hydra would parse a bare true/false as a bool, but a
    # config-group choice must be a string (see armrepro.config.normalize_overrides)
    args = normalize_overrides(sys.argv[1:] if argv is None else argv)
    plan_only, write_only = PLAN_FLAG in args, WRITE_PLAN_FLAG in args
    args = [a for a in args if a not in (PLAN_FLAG, WRITE_PLAN_FLAG)]
    problem = precheck(args)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        sys.exit(1)
    if plan_only:  # the runs and their cost, nothing trained or written
        from armrepro.study.plan import show

        sys.exit(show(args))
    _show_schema_warning_once()  # the plan composes the config too
    if write_only or _is_sweep_run(args):
        _write_plan(args, strict=write_only)
        if write_only:
            sys.exit(0)
    sys.argv = [sys.argv[0], *args]
    reset_elsewhere()
    try:
        main()
    except BrokenPipeError:  # `python -m armrepro --help | head`: the reader left, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except KeyboardInterrupt:  # Ctrl-C: a sweep has said "stopped: N of M done ..." (runs.progress)
        sys.exit(130)
    held = unfinished_elsewhere()
    if held:
        seeds = ", ".join(f"{Path(d['run_dir']).relative_to(Path(d['run_dir']).parents[3])} ({d['holder']})"
                          for d in held[:20])
        print(f"[armrepro] {len(held)} run(s) were being trained by another process and are still unfinished: "
              f"{seeds}{' ...' if len(held) > 20 else ''}; rerun this command once they end (finished runs "
              f"are skipped)", file=sys.stderr)
        sys.exit(HELD_ELSEWHERE)


def _is_sweep_run(args: Sequence[str]) -> bool:
    """True when ``args`` trains a ``-m`` sweep (not ``--cfg``, ``--info``, ``--help`` or another config)."""
    a = hydra_flags(args)
    others = ("help", "hydra_help", "shell_completion", "config_path", "config_name", "config_dir",
              "experimental_rerun", "cfg", "info", "version")
    return bool(a.multirun) and not any(getattr(a, name, None) for name in others)


def _write_plan(args: Sequence[str], strict: bool) -> None:
    """Write the sweep's plan.json before it trains (``armrepro.study.plan.write_sweep_plan``).

    ``strict`` (``--write-plan``): a sweep that has no plan ends with one ``error:`` line (exit 1) and
    the plan's path is printed; otherwise the sweep trains without one, saying why on one line (a job
    whose config is rejected fails on its own, as without a plan).
    """
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from armrepro.study.plan import write_sweep_plan

    try:
        path = write_sweep_plan(args)
    except (ValueError, HydraException, OmegaConfBaseException) as err:  # ConfigError is a ValueError
        if strict:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(1)
        print(f"[armrepro] no plan.json written for this sweep: {err}", file=sys.stderr)
        return
    if strict:
        print(path)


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
