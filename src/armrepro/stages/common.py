"""What every pipeline stage shares: arguments, table locations under an outputs root, the
check that the profile's runs are all there, metadata files, and a process pool over runs."""

from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, TypeVar

import pandas as pd

from armrepro.stages import tables
from armrepro.stages.defaults import StageParser
from armrepro.stages.grid import GridRun, expand_grid, split_finished

T = TypeVar("T")
R = TypeVar("R")


def parser(prog: str, description: str, sources: Sequence[str], argv: Sequence[str] | None = None) -> StageParser:
    """Argument parser with the options every stage over runs takes (defaults: ``sources`` of params.yaml)."""
    ap = StageParser(prog, description, ("profile", *sources), argv)
    ap.add_param("--profile", help="profile whose sweep grid is reported (paper|quick|smoke)")
    ap.add_argument("--outputs", default=str(tables.OUTPUTS), help="outputs root")
    ap.add_param("--allow-partial", action="store_true",
                 help="go on when runs are missing (the report then says so at its top)")
    ap.add_param("--jobs", type=int, help="worker processes")
    return ap


def at(path: Path, outputs: str | Path) -> Path:
    """A ``tables`` path relocated under another outputs root."""
    return Path(outputs) / Path(path).relative_to(tables.OUTPUTS)


def runs_root(outputs: str | Path, profile: str) -> Path:
    """Where the runs of ``profile`` live (``out_root`` of ``conf/config.yaml``: one root per profile)."""
    return at(tables.RUNS_ROOT, outputs) / profile


def select_runs(profile: str, outputs: str | Path, allow_partial: bool, stage: str) -> tuple[list[GridRun], list[str]]:
    """Finished runs of the profile's grid; exits with the list of missing runs unless allowed."""
    root = runs_root(outputs, profile)
    finished, missing = split_finished(expand_grid(profile), root)
    lines = [f"{r.key.relpath}: {why}" for r, why in missing]
    if missing:
        msg = (f"{stage}: {len(missing)} of {len(missing) + len(finished)} runs of profile '{profile}' "
               f"are missing or unfinished under {root}:\n  " + "\n  ".join(lines[:50])
               + ("\n  ..." if len(lines) > 50 else ""))
        if not allow_partial:
            sys.exit(msg + "\nTrain them (python -m armrepro -m profile=" + profile
                     + ") or pass --allow-partial for a report that says it is partial.")
        print(msg + "\n(--allow-partial: continuing without them)", file=sys.stderr)
    if not finished:
        sys.exit(f"{stage}: no finished run of profile '{profile}' under {root}")
    return finished, lines


def run_frame(rows: list[dict[str, Any]], columns: list[str]) -> pd.DataFrame:
    """DataFrame with exactly ``columns``, in order (missing columns are an error)."""
    df = pd.DataFrame(rows)
    absent = [c for c in columns if c not in df.columns]
    if rows and absent:
        raise KeyError(f"rows lack columns {absent}")
    return df.reindex(columns=columns)


def key_columns(run: GridRun) -> dict[str, Any]:
    """The run-coordinate columns of every table."""
    k = run.key
    return {"algo": k.algo, "her": k.her, "strength": k.strength, "seed": k.seed, "condition": k.condition}


def write_csv(df: pd.DataFrame, path: Path) -> None:
    """Write a table atomically with a fixed float format (stable bytes across reruns)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    df.to_csv(tmp, index=False, float_format="%.10g")
    os.replace(tmp, path)


def write_meta(path: Path, meta: dict[str, Any]) -> None:
    """Write a stage's metadata JSON atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2, sort_keys=True, default=str))
    os.replace(tmp, path)


def map_runs(fn: Callable[[T], R], items: Iterable[T], jobs: int, desc: str) -> list[R]:
    """``[fn(x) for x in items]`` over ``jobs`` processes, in order, with a progress bar on a TTY."""
    from tqdm import tqdm

    items = list(items)
    bar = tqdm(total=len(items), desc=desc, unit="run", disable=not sys.stderr.isatty())
    out: list[R] = []
    try:
        if jobs <= 1 or len(items) <= 1:
            for x in items:
                out.append(fn(x))
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                for r in pool.map(fn, items):
                    out.append(r)
                    bar.update(1)
    finally:
        bar.close()
    return out


class Timer:
    """Wall-clock seconds since construction."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()

    @property
    def seconds(self) -> float:
        """Elapsed wall time [s]."""
        return time.perf_counter() - self.t0
