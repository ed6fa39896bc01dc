"""The study's own arm for the report's drawings (Figs 1 and 5): a run's ``config.yaml``, else the default arm.

The evaluate stage writes, into each run's evaluation log (the ``mcap`` column of ``eval/runs.csv``), the
directory of the run it evaluated (metadata ``run``, key ``run_dir``). The arm is the ``arm`` section of
that run's ``config.yaml`` (read with ``yaml.safe_load``; lists become tuples), at strength 1 (the drawing's;
the muscle forces scale with the condition's strength). Every run of a study shares its arm (a study is one
variant of the code defaults), so the first run whose log and config are readable is used. Without one (the
published results commit neither logs nor runs) the drawing uses ``ArmParams()``, and says why.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import yaml

from armrepro.arm import ArmParams
from armrepro.logs import read_reach_log
from armrepro.report.inputs import ReportInputs, resolve_log
from armrepro.runs import layout
from armrepro.runs.config_file import CONFIG_MAX_BYTES

RUN_METADATA, RUN_DIR_KEY = "run", "run_dir"  # where the evaluate stage names the run in its log
MAX_LOGS = 3  # evaluation logs tried before falling back to the default arm


@dataclass(frozen=True)
class StudyArm:
    """The arm drawn: its parameters, the config.yaml they were read from (None: the default), and why not."""

    params: ArmParams
    source: Path | None = None
    why_default: str = ""


def _tuples(value: Any) -> Any:
    """YAML lists as the tuples ``ArmParams`` holds (nested lists too)."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def arm_from_config(path: Path) -> ArmParams:
    """``ArmParams`` (strength 1) from the ``arm`` section of a run's config.yaml; ValueError naming what is wrong."""
    path = Path(path)
    if path.stat().st_size > CONFIG_MAX_BYTES:
        raise ValueError(f"{path}: larger than a run's config.yaml")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not YAML ({type(err).__name__})") from None
    arm = data.get("arm") if isinstance(data, dict) else None
    if not isinstance(arm, dict) or not arm:
        raise ValueError(f"{path}: no `arm` section")
    names = {f.name for f in fields(ArmParams)} - {"strength"}
    unknown = sorted(set(map(str, arm)) - names)
    if unknown:
        raise ValueError(f"{path}: `arm` has keys ArmParams does not: {', '.join(unknown)}")
    try:
        return ArmParams(**{str(k): _tuples(v) for k, v in arm.items()})
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: `arm` refused by ArmParams ({str(err).splitlines()[0][:160]})") from None


def _run_dir_named(log_path: Path) -> str | None:
    """The run directory an evaluation log names (None: unreadable, or none named)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            meta = read_reach_log(log_path).metadata
    except (OSError, ValueError):
        return None
    named = meta.get(RUN_METADATA, {}).get(RUN_DIR_KEY)
    return str(named) if named else None


def _find_dir(named: str, outputs: Path) -> Path | None:
    """A run directory named in a log: absolute, or relative to the study, one of its parents or the cwd."""
    p = Path(named)
    candidates = [p] if p.is_absolute() else [outputs / p, *(a / p for a in outputs.parents), p]
    return next((c for c in candidates if (c / layout.CONFIG_FILE).is_file()), None)


def study_arm(inp: ReportInputs) -> StudyArm:
    """The arm of the study ``inp``: read from one of its runs' config.yaml, else the default, with the reason."""
    runs = inp.eval_runs
    if runs.empty or "mcap" not in runs.columns:
        return StudyArm(ArmParams(), why_default="the study has no evaluated run")
    logs = [(str(m), p) for m, p in ((m, resolve_log(m, inp.outputs)) for m in runs["mcap"]) if p is not None]
    if not logs:
        return StudyArm(ArmParams(), why_default="none of its evaluation logs, which name the runs' directories, "
                                                 "is here")
    reasons = []
    for shown, log in logs[:MAX_LOGS]:
        named = _run_dir_named(log)
        if named is None:
            reasons.append(f"the evaluation log `{shown}` names no run directory")
            continue
        found = _find_dir(named, Path(inp.outputs))
        if found is None:
            reasons.append(f"the run directory `{named}` named by its evaluation log is not here")
            continue
        try:
            return StudyArm(arm_from_config(found / layout.CONFIG_FILE), source=found / layout.CONFIG_FILE)
        except (OSError, ValueError) as err:
            reasons.append(str(err))
    return StudyArm(ArmParams(), why_default=reasons[0])


__all__ = ["MAX_LOGS", "StudyArm", "arm_from_config", "study_arm"]
