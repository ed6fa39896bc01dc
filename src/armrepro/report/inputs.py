"""Load the stage tables and metadata the report is built from (paths from ``armrepro/publish/tables.py``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from armrepro.algorithms import condition_label

from armrepro.publish import tables

STRENGTH_DIGITS = 4  # strengths are read at this many decimals, so 0.5 and 0.50000001 are one strength

#: table name -> (path under the default outputs root, columns, stage that writes it)
REQUIRED_TABLES: dict[str, tuple[Path, list[str], str]] = {
    "eval_runs": (tables.EVAL_RUNS, tables.EVAL_RUN_COLUMNS, "evaluate"),
    "eval_curves": (tables.EVAL_CURVES, tables.EVAL_CURVE_COLUMNS, "evaluate"),
    "shrink_runs": (tables.SHRINK_RUNS, tables.SHRINK_RUN_COLUMNS, "shrink_target"),
    "coact_hist": (tables.COACT_HIST, tables.COACT_HIST_COLUMNS, "coactivation"),
    "coact_extremes": (tables.COACT_EXTREMES, tables.COACT_EXTREME_COLUMNS, "coactivation"),
    "coact_nactive": (tables.COACT_NACTIVE, tables.COACT_NACTIVE_COLUMNS, "coactivation"),
}
#: tables of the optional stages (backend comparison, behaviour, robustness) and the per-reach table
#: (absent -> empty, and the report says the stage was not run)
OPTIONAL_TABLES: dict[str, tuple[Path, list[str], str]] = {
    "eval_reaches": (tables.EVAL_REACHES, tables.EVAL_REACH_COLUMNS, "evaluate"),
    "compare_runs": (tables.COMPARE_RUNS, tables.EVAL_RUN_COLUMNS, "backend_compare"),
    "compare_curves": (tables.COMPARE_CURVES, tables.EVAL_CURVE_COLUMNS, "backend_compare"),
    "behav_runs": (tables.BEHAV_RUNS, tables.BEHAV_RUN_COLUMNS, "behaviour"),
    "coact_extremes_move": (tables.COACT_EXTREMES_MOVE, tables.COACT_EXTREME_COLUMNS, "coactivation"),
    "coact_nactive_move": (tables.COACT_NACTIVE_MOVE, tables.COACT_NACTIVE_COLUMNS, "coactivation"),
    "behav_counts": (tables.BEHAV_COUNTS, tables.BEHAV_COUNT_COLUMNS, "behaviour"),
    "extra_runs": (tables.EXTRA_RUNS, tables.EXTRA_RUN_REPORT_COLUMNS, "extra_training"),
    "robust_cells": (tables.ROBUST_CELLS, tables.ROBUST_CELL_COLUMNS, "robustness"),
}
META_FILES: dict[str, Path] = {
    "evaluate": tables.EVAL_META,
    "shrink_target": tables.SHRINK_META,
    "coactivation": tables.COACT_META,
}


class MissingInputError(RuntimeError):
    """A table the report needs is absent or lacks columns; the message says which and why."""


def under(path: Path, outputs: str | Path) -> Path:
    """A path of ``armrepro/publish/tables.py`` (relative to ``tables.OUTPUTS``) relocated under ``outputs``."""
    return Path(outputs) / Path(path).relative_to(tables.OUTPUTS)


def _as_bool(s: pd.Series) -> pd.Series:
    if s.dtype == bool:
        return s
    return s.map(lambda v: str(v).strip().lower() in {"true", "1", "1.0", "yes"}).astype(bool)


def normalize(df: pd.DataFrame) -> pd.DataFrame:
    """Canonical run coordinates: ``her`` bool, ``strength`` float (4 dp), ``condition`` string."""
    df = df.copy()
    if "her" in df.columns:
        df["her"] = _as_bool(df["her"])
    if "strength" in df.columns:
        df["strength"] = pd.to_numeric(df["strength"], errors="coerce").astype(float).round(STRENGTH_DIGITS)
    if "algo" in df.columns and "condition" not in df.columns and "her" in df.columns:
        df["condition"] = [condition_label(a, bool(h)) for a, h in zip(df["algo"], df["her"])]
    if "condition" in df.columns:
        df["condition"] = df["condition"].astype(str)
    for c in ("trained", "success"):
        if c in df.columns:
            df[c] = _as_bool(df[c])
    return df


def table_file(path: Path) -> Path | None:
    """The file holding the table ``path``: itself, or its gzipped copy ``<path>.gz`` (published results); None if neither."""
    packed = path.with_name(path.name + ".gz")
    return path if path.is_file() else packed if packed.is_file() else None


def read_table(path: Path, columns: list[str], stage: str) -> pd.DataFrame:
    """Read one stage table (or its ``.gz`` copy); raise :class:`MissingInputError` if absent or lacking columns."""
    found = table_file(path)
    if found is None:
        raise MissingInputError(f"required table {path} not found: run the {stage} stage first "
                                f"(python -m armrepro.stages.{stage}, or dvc repro)")
    path = found
    try:
        df = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        df = pd.DataFrame(columns=columns)
    except (UnicodeDecodeError, pd.errors.ParserError, EOFError, OSError) as exc:
        raise MissingInputError(f"table {path} is unreadable ({type(exc).__name__}: "
                                f"{str(exc).strip()[:200]}); rerun the {stage} stage") from None
    absent = [c for c in columns if c not in df.columns]
    if absent:
        raise MissingInputError(f"table {path} lacks columns {absent} (written by the {stage} stage; "
                                f"expected {columns})")
    return normalize(df)


def read_meta(path: Path) -> dict[str, Any] | None:
    """A stage's meta.json as a dict, or None if it is absent or unreadable."""
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


@dataclass
class ReportInputs:
    """Everything the report reads: stage tables (DataFrames) and stage metadata (dicts)."""

    outputs: Path
    eval_runs: pd.DataFrame
    eval_curves: pd.DataFrame
    shrink_runs: pd.DataFrame
    coact_hist: pd.DataFrame
    coact_extremes: pd.DataFrame
    coact_nactive: pd.DataFrame
    meta: dict[str, dict[str, Any]] = field(default_factory=dict)
    missing_meta: list[str] = field(default_factory=list)
    eval_reaches: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.EVAL_REACH_COLUMNS))
    compare_runs: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.EVAL_RUN_COLUMNS))
    compare_curves: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.EVAL_CURVE_COLUMNS))
    behav_runs: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.BEHAV_RUN_COLUMNS))
    coact_extremes_move: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.COACT_EXTREME_COLUMNS))
    coact_nactive_move: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.COACT_NACTIVE_COLUMNS))
    behav_counts: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.BEHAV_COUNT_COLUMNS))
    #: hook for the extra-training stage (§IV.A): empty until ``extra_training/runs.csv`` exists
    extra_runs: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.EXTRA_RUN_REPORT_COLUMNS))
    behav_meta: dict[str, Any] | None = None  # meta.json of the behaviour stage, None if not run
    robust_cells: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=tables.ROBUST_CELL_COLUMNS))
    robust_meta: dict[str, Any] | None = None  # meta.json of the robustness stage, None if not run
    compare_meta: dict[str, Any] | None = None  # meta.json of the backend-compare stage, None if not run
    sensitivity_index: dict[str, Any] | None = None  # index.json of the sensitivity stage, None if not run
    #: set by ``publish --rerender``: the clean commit whose code the runs' fingerprint was matched to
    #: ({"commit", "recorded_commit", "fingerprint", "how"}); None: the runs' recorded commit stands
    provenance: dict[str, Any] | None = None
    #: unreadable inputs the report itself met (example-reach logs): {"stage", "run", "file", "reason"}
    bad_inputs_found: list[dict[str, str]] = field(default_factory=list)

    @property
    def eval_meta(self) -> dict[str, Any]:
        """Metadata of the evaluate stage ({} if absent)."""
        return self.meta.get("evaluate", {})


def load(outputs: str | Path) -> ReportInputs:
    """Read every required table and the stages' meta.json under ``outputs``."""
    outputs = Path(outputs)
    frames = {name: read_table(under(path, outputs), cols, stage)
              for name, (path, cols, stage) in REQUIRED_TABLES.items()}
    meta: dict[str, dict[str, Any]] = {}
    missing: list[str] = []
    for stage, path in META_FILES.items():
        m = read_meta(under(path, outputs))
        if m is None:
            missing.append(str(under(path, outputs)))
        else:
            meta[stage] = m
    optional = {name: read_table(under(path, outputs), cols, stage)
                for name, (path, cols, stage) in OPTIONAL_TABLES.items() if table_file(under(path, outputs))}
    return ReportInputs(outputs=outputs, meta=meta, missing_meta=missing, **frames, **optional,
                        compare_meta=read_meta(under(tables.COMPARE_META, outputs)),
                        behav_meta=read_meta(under(tables.BEHAV_META, outputs)),
                        robust_meta=read_meta(under(tables.ROBUST_META, outputs)))


def missing_runs(inp: ReportInputs) -> list[str]:
    """Runs the stages' metadata lists as missing (deduplicated, in order), plus count shortfalls."""
    out: list[str] = []
    for stage in META_FILES:
        m = inp.meta.get(stage, {})
        for item in m.get("missing_runs") or []:
            text = (", ".join(f"{k}={v}" for k, v in item.items()) if isinstance(item, dict) else str(item))
            if text not in out:
                out.append(text)
    return out


def partial_reasons(inp: ReportInputs) -> list[str]:
    """Why the run set is partial (empty list if it is complete as far as the metadata tells)."""
    reasons: list[str] = []
    for stage in META_FILES:
        m = inp.meta.get(stage, {})
        if m.get("partial"):
            reasons.append(f"the {stage} stage ran on a partial set of runs (meta.json: partial = true)")
    expected = inp.eval_meta.get("expected_runs")
    n = len(inp.eval_runs)
    skipped = {b.get("run") for b in inp.eval_meta.get("bad_inputs") or [] if isinstance(b, dict)}
    if isinstance(expected, int) and n + len(skipped) < expected:  # skipped runs: see bad_inputs()
        where = tables.EVAL_RUNS.relative_to(tables.OUTPUTS)
        reasons.append(f"{n} of {expected} expected runs are in {where}"
                       + (f" ({len(skipped)} skipped for unreadable inputs)" if skipped else ""))
    if missing_runs(inp) and not reasons:
        reasons.append("the stages' metadata lists missing runs")
    return reasons


def stale_runs(inp: ReportInputs) -> list[str]:
    """Runs the stages accepted although the code changed since they were trained (``--keep-stale``)."""
    out: list[str] = []
    for stage in META_FILES:
        for r in inp.meta.get(stage, {}).get("stale_runs") or []:
            if r not in out:
                out.append(r)
    return out


def bad_inputs(inp: ReportInputs) -> list[dict[str, str]]:
    """Unreadable inputs the stages skipped (``--allow-bad-inputs``, their meta.json ``bad_inputs``) and
    those the report met itself: dicts with ``stage``, ``run``, ``file`` and ``reason``."""
    metas = [(stage, inp.meta.get(stage, {})) for stage in META_FILES]
    metas.append(("backend_compare", inp.compare_meta or {}))
    out: list[dict[str, str]] = []
    for stage, m in metas:
        for b in m.get("bad_inputs") or []:
            entry = ({"stage": stage, **{k: str(b.get(k, "?")) for k in ("run", "file", "reason")}}
                     if isinstance(b, dict) else {"stage": stage, "run": "?", "file": "?", "reason": str(b)})
            if entry not in out:
                out.append(entry)
    return out + [b for b in inp.bad_inputs_found if b not in out]


def resolve_log(mcap: Any, outputs: Path) -> Path | None:
    """Path of a run's MCAP log from the ``mcap`` column (relative to the outputs root, the repo
    root or the working directory, or absolute); None if no such file exists."""
    if not isinstance(mcap, str) or not mcap.strip():
        return None
    p = Path(mcap)
    candidates = [p] if p.is_absolute() else []
    if not p.is_absolute():
        if p.parts and p.parts[0] == tables.OUTPUTS.name:
            candidates.append(outputs / Path(*p.parts[1:]))
        candidates += [outputs / p, outputs.parent / p, p]
    for c in candidates:
        if c.is_file():
            return c
    return None
