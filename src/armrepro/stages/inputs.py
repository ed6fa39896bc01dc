"""What a stage reads from a run (or from another stage), checked against its schema before it is used.

Every reader here returns the whole, valid input or raises :class:`BadInputError` naming the run,
the file and what is wrong: a learning curve with other than the run's evaluation points, other
columns, a half row or non-finite values; a ``model.zip`` that cannot be loaded; an MCAP log that
is not complete (:func:`armrepro.logs.complete.read_complete_log`). A stage stops on the first
one unless ``--allow-bad-inputs`` (``pipeline.allow-bad-inputs``) is given; then it skips the
run, lists it under ``bad_inputs`` in its ``meta.json`` and the report shows it at its top.
"""

from __future__ import annotations

import io
import math
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import numpy as np
import pandas as pd

from armrepro.publish import tables
from armrepro.runs import layout
from armrepro.study.spec import RunSpec

T = TypeVar("T")

ALLOW_HINT = ("Retrain or re-evaluate the run (or restore the file), or pass --allow-bad-inputs "
              "(pipeline.allow-bad-inputs) to skip it; the report then lists it at its top.")


@dataclass(frozen=True)
class BadInput:
    """An input a stage could not use: the run (its grid path), the file and why."""

    run: str
    file: str
    reason: str

    def __str__(self) -> str:
        return f"{self.run}: {self.file}: {self.reason}"

    def as_dict(self) -> dict[str, str]:
        """The entry of a stage's ``meta.json`` ``bad_inputs`` list."""
        return asdict(self)


class BadInputError(Exception):
    """A stage input that is unreadable or breaks its schema; ``bad`` says which run, file and why."""

    def __init__(self, bad: BadInput) -> None:
        super().__init__(str(bad))
        self.bad = bad

    def __reduce__(self) -> tuple[Any, ...]:  # survives the trip back from a worker process
        return (BadInputError, (self.bad,))


def _fail(run: RunSpec | str, path: Path, reason: str) -> NoReturn:
    name = run if isinstance(run, str) else run.key.relpath
    raise BadInputError(BadInput(name, Path(path).as_posix(), reason))


def read_curve(run: RunSpec) -> pd.DataFrame:
    """A run's ``learning_curve.csv``, checked against ``tables.CURVE_COLUMNS`` and the run's config.

    The rows must be exactly the evaluation points of the run's profile (``eval_points``), each of
    ``profile.n_eval_reaches`` reaches, with every value finite except the time-to-target columns,
    which are NaN exactly when no reach succeeded (``tables.CURVE_NAN_COLUMNS``).
    """
    from armrepro.runs.schedule import eval_points

    path = run.run_dir / layout.CURVE_FILE
    prof = run.config.profile
    try:
        raw = path.read_bytes()
    except OSError as exc:
        _fail(run, path, f"unreadable ({type(exc).__name__}: {exc.strerror or exc})")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        _fail(run, path, f"not a text CSV (byte {exc.start} is 0x{raw[exc.start]:02x}, not UTF-8): "
                         "a damaged or foreign file")
    if not text.endswith("\n"):
        _fail(run, path, "the last row is cut off (no line end): the file is truncated")
    try:
        df = pd.read_csv(io.StringIO(text))
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        _fail(run, path, f"not a readable CSV ({type(exc).__name__}: {str(exc).strip()})")
    if list(df.columns) != tables.CURVE_COLUMNS:
        _fail(run, path, f"columns {list(df.columns)} are not {tables.CURVE_COLUMNS}")
    for c in df.columns:
        if not pd.api.types.is_numeric_dtype(df[c]):
            bad = df.loc[pd.to_numeric(df[c], errors="coerce").isna() & df[c].notna(), c]
            _fail(run, path, f"column {c} holds non-numbers (row {bad.index[0] + 1}: {bad.iloc[0]!r})")
    want = eval_points(prof.total_timesteps, prof.eval_every)
    steps = df["step"].tolist()
    if steps != want:
        _fail(run, path, f"evaluation steps {_short(steps)} are not the run's {_short(want)} (eval_points("
                         f"total_timesteps={prof.total_timesteps}, eval_every={prof.eval_every}))")
    for c in tables.CURVE_COLUMNS:
        v = df[c].to_numpy(float)
        allowed_nan = c in tables.CURVE_NAN_COLUMNS
        bad_rows = np.flatnonzero(np.isinf(v) if allowed_nan else ~np.isfinite(v))
        if bad_rows.size:
            i = int(bad_rows[0])
            _fail(run, path, f"{c} = {v[i]} at step {steps[i]} is not finite")
    if not (df["n_reaches"] == prof.n_eval_reaches).all():
        _fail(run, path, f"n_reaches {sorted(set(df['n_reaches']))} is not the profile's n_eval_reaches = "
                         f"{prof.n_eval_reaches}")
    frac = df["fraction_success"].to_numpy(float)
    if ((frac < 0) | (frac > 1)).any():
        _fail(run, path, "fraction_success outside [0, 1]")
    for c in tables.CURVE_NAN_COLUMNS:
        mismatch = np.flatnonzero(np.isnan(df[c].to_numpy(float)) != (frac == 0))
        if mismatch.size:
            i = int(mismatch[0])
            _fail(run, path, f"{c} = {df[c].iat[i]} at step {steps[i]} with fraction_success {frac[i]} "
                             "(it is NaN exactly when no reach succeeded)")
    return df


def read_stage_table(path: Path, columns: Sequence[str], stage: str, writer: str) -> pd.DataFrame:
    """A table another stage (``writer``) wrote, with ``columns``; exits naming the file if it is absent,
    unreadable or lacks columns (``stage``: the stage reading it)."""
    rerun = f"run the {writer} stage (python -m armrepro.stages.{writer}, or dvc repro)"
    if not path.is_file():
        sys.exit(f"{stage}: {path} not found: {rerun}")
    try:
        df = pd.read_csv(path)
    except (UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        sys.exit(f"{stage}: {path} is unreadable ({type(exc).__name__}: {str(exc).strip()[:200]}): {rerun}")
    absent = [c for c in columns if c not in df.columns]
    if absent:
        sys.exit(f"{stage}: {path} lacks columns {absent}: {rerun}")
    return df


def _short(values: Sequence[Any], limit: int = 8) -> str:
    vals = list(values)
    if len(vals) <= limit:
        return f"{vals}"
    return f"[{', '.join(map(str, vals[:4]))}, ..., {', '.join(map(str, vals[-2:]))}] ({len(vals)} points)"


def read_checked_done(run: RunSpec, required: Sequence[str] = ()) -> Mapping[str, Any]:
    """The run's ``done.json`` record (:func:`armrepro.runs.done_record.read_done`), with the ``required`` keys too;
    BadInputError naming the file if it is damaged, foreign, not a bounded regular file, or lacks one."""
    from armrepro.runs.done_record import BadDoneFile, read_done

    path = run.run_dir / layout.DONE_FILE
    try:
        done = read_done(path)
    except BadDoneFile as exc:
        _fail(run, path, str(exc).removeprefix(f"{path}: "))
    except OSError as exc:
        _fail(run, path, f"unreadable ({type(exc).__name__}: {exc.strerror or exc})")
    absent = [k for k in required if k not in done]
    if absent:
        _fail(run, path, f"lacks {', '.join(absent)} (training writes them): retrain the run")
    return done


def load_checked_controller(run: RunSpec) -> Any:
    """The run's trained controller (``armrepro.runs.load_controller``); BadInputError if it cannot load.

    The run's config.yaml is read first, so a damaged config is reported as such, not as the model's fault.
    """
    from armrepro.runs import load_controller, load_run_config

    try:
        load_run_config(run.run_dir)
    except Exception as exc:  # noqa: BLE001 - cut, damaged, a YAML tag, another schema, a refused value
        _fail(run, run.run_dir / layout.CONFIG_FILE,
              f"the run's config cannot be read ({type(exc).__name__}: {str(exc).strip()[:300]})")
    path = run.run_dir / layout.MODEL_FILE
    try:
        return load_controller(run.run_dir)
    except Exception as exc:  # truncated / damaged zip, missing entries, bad tensors, ...
        _fail(run, path, f"the controller cannot be loaded ({type(exc).__name__}: {str(exc).strip()[:300]})")


def start_state(run: RunSpec) -> np.ndarray | None:
    """Where the run's stage evaluations start: None (the seeded rest posture), or under
    ``evaluation.start=training`` the training arm's state at the end of training (10,), read from
    ``final_state/`` (weights-only / no-pickle loaders); BadInputError if it is missing or unreadable."""
    if str(run.config.evaluation.start) != "training":
        return None
    from armrepro.runs.artifacts import CHECKPOINT_COMPLETE
    from armrepro.runs.backends import saved_arm_state

    state = run.run_dir / layout.FINAL_STATE_DIR
    if not (state / CHECKPOINT_COMPLETE).is_file():
        _fail(run, state, "no complete end-of-training state: the evaluation starts from it (evaluation.start=training)")
    try:
        return saved_arm_state(state)
    except Exception as exc:
        _fail(run, state, f"the end-of-training arm state cannot be read ({type(exc).__name__}: {str(exc)[:200]})")


def check_final_state(run: RunSpec) -> None:
    """The run's ``final_state/`` (what extra training resumes from) is complete and every file of it reads
    with the weights-only / no-pickle loaders; BadInputError naming the file if not (truncated, planted)."""
    from armrepro.batched.trainer import CHECKPOINT_FILE
    from armrepro.storage.plainstate import load_npz, load_torch
    from armrepro.rl.checkpoint import FILES
    from armrepro.runs.artifacts import CHECKPOINT_COMPLETE

    state = run.run_dir / layout.FINAL_STATE_DIR
    if not (state / CHECKPOINT_COMPLETE).is_file():
        _fail(run, state, "no complete end-of-training state: extra training resumes from it (retrain the run)")
    for name in ([CHECKPOINT_FILE] if str(run.config.backend) == "batched" else list(FILES)):
        path = state / name
        if not path.exists() and not path.is_symlink():
            _fail(run, path, "missing from the end-of-training state: extra training resumes from it")
        try:
            (load_torch if path.suffix == ".pt" else load_npz)(path)
        except Exception as exc:  # noqa: BLE001 - cut, damaged, a pickle that is not plain state
            first = (str(exc).strip().splitlines() or [""])[0][:200]
            _fail(run, path, f"the end-of-training state cannot be read ({type(exc).__name__}: {first})")


def stacked_starts(starts: Sequence[np.ndarray | None]) -> np.ndarray | None:
    """The :func:`start_state` of a group's runs as (K, 10), or None when they start seeded."""
    if all(s is None for s in starts):
        return None
    if any(s is None for s in starts):
        raise ValueError("a group mixes seeded and training-posture evaluation starts")
    return np.stack(list(starts))


def read_checked_log(run: RunSpec | str, path: Path, n_reaches: int | None = None) -> Any:
    """A complete MCAP reach log of a run (``n_reaches`` reaches, if given); BadInputError if it is not."""
    from armrepro.logs.complete import IncompleteLogError, read_complete_log

    try:
        return read_complete_log(path, n_reaches)
    except IncompleteLogError as exc:
        _fail(run, path, str(exc).removeprefix(f"{Path(path)}: "))


def check_final_log(run: RunSpec, curve: pd.DataFrame) -> None:
    """The run's ``final_eval.mcap`` is complete and agrees with the last point of its learning curve."""
    path = run.run_dir / layout.EVAL_LOG_FILE
    log = read_checked_log(run, path, run.config.profile.n_eval_reaches)
    logged = float(log.reaches["success"].mean())
    last = float(curve["fraction_success"].iat[-1])
    if not math.isclose(logged, last, abs_tol=1e-9):
        _fail(run, path, f"its reaches succeed {logged:.4g} of the time, the learning curve's last point "
                         f"says {last:.4g}: the log is not this run's final evaluation")


def map_checked(stage: str, fn: Callable[[T], dict[str, Any]], items: Sequence[T],
                jobs: int) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """``map_runs(fn, items)`` of a stage whose per-run ``fn`` checks its inputs (see :func:`skipped`):
    (results of the runs used, ``bad_inputs`` of the runs skipped).

    Exits naming the run and the file at the first bad input ``fn`` raises; exits too when every
    run was skipped (nothing to compute on).
    """
    from armrepro.stages.common import map_runs

    with stop_on_bad_input(stage):
        results = map_runs(fn, items, jobs, stage)
    good, bad = split_bad(results)
    note_skipped(stage, bad)
    if items and not good:
        sys.exit(f"{stage}: every run was skipped for an unreadable input; nothing to compute on")
    return good, bad


def split_bad(results: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """(results of the runs that were used, ``bad_inputs`` entries of the runs that were skipped)."""
    good = [r for r in results if "bad_input" not in r]
    return good, [r["bad_input"] for r in results if "bad_input" in r]


def skipped(bad: BadInputError, allowed: bool) -> dict[str, Any]:
    """The result of a run whose input is bad: re-raise unless ``allowed``, else ``{"bad_input": ...}``."""
    if not allowed:
        raise bad
    return {"bad_input": bad.bad.as_dict()}


@contextmanager
def stop_on_bad_input(stage: str) -> Iterator[None]:
    """Turn a :class:`BadInputError` escaping the block into the stage's exit, naming run, file and hint."""
    try:
        yield
    except BadInputError as exc:
        sys.exit(f"{stage}: unreadable input of run {exc.bad.run}:\n  {exc.bad.file}: {exc.bad.reason}\n"
                 + ALLOW_HINT)


def note_skipped(stage: str, bad: list[dict[str, str]]) -> None:
    """Say on stderr which runs a stage skipped for bad inputs (``--allow-bad-inputs``)."""
    if not bad:
        return
    lines = "".join(f"\n  {b['run']}: {b['file']}: {b['reason']}" for b in bad[:50])
    more = "\n  ..." if len(bad) > 50 else ""
    print(f"{stage}: {len(bad)} run(s) skipped for unreadable inputs (--allow-bad-inputs):{lines}{more}",
          file=sys.stderr)


__all__ = ["ALLOW_HINT", "BadInput", "BadInputError", "check_final_log", "check_final_state", "load_checked_controller",
           "map_checked", "note_skipped", "read_checked_done", "read_checked_log", "read_curve", "read_stage_table", "skipped",
           "split_bad", "stop_on_bad_input"]
