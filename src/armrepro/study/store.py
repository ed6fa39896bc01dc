"""Where a study's plan lives, written atomically and read back checked against the study asked for.

A study is named by its out_root, backend and overrides (``armrepro.study.expand.study_overrides``):
the profile's own study (no overrides) has ``<out_root>/<backend>/plan.json``, any other
``<out_root>/<backend>/plans/<digest of its overrides>.json`` (:func:`plan_path`). Both lie beside the
runs they describe, inside the train stage's DVC output. :func:`load_plan` is what every reader
calls: a plan that is missing, unreadable, of another study or out of date (conf/ or the code that
expands a sweep changed since it was written) is a :class:`~armrepro.study.spec.PlanError` whose
message is one line starting with the file.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from collections.abc import Sequence
from pathlib import Path

from armrepro.study.spec import PlanError, StudyPlan

PLAN_FILE = "plan.json"
PLANS_DIR = "plans"
#: A plan of the largest grid (256 runs) is about 100 KiB; anything far above this is not one.
PLAN_MAX_BYTES = 64 << 20


class PlanMissing(PlanError):
    """There is no plan file for the study asked for."""


def plan_path(out_root: str | Path, backend: str, overrides: Sequence[str] = ()) -> Path:
    """The plan file of the study of ``overrides`` (study overrides) under ``out_root/<backend>``."""
    root = Path(out_root) / str(backend)
    if not overrides:
        return root / PLAN_FILE
    digest = hashlib.sha256(json.dumps(list(overrides)).encode()).hexdigest()[:16]
    return root / PLANS_DIR / f"{digest}.json"


def path_of(plan: StudyPlan) -> Path:
    """Where ``plan`` is kept (:func:`plan_path` of its own fields)."""
    return plan_path(plan.out_root, plan.backend, plan.overrides)


def write_plan(plan: StudyPlan) -> Path:
    """Write ``plan`` to :func:`path_of` atomically (beside it, then renamed); returns the path."""
    path = path_of(plan)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")  # two sweeps of one study may write it at once
    tmp.write_text(plan.to_json(), encoding="utf-8")
    os.replace(tmp, path)
    return path


#: Plans read in this process, by file state (path, inode, size, mtime) and out_root: a stage that needs its
#: plan twice reads it once; a plan written again is read again.
_read: dict[tuple[str, int, int, int, str], StudyPlan] = {}


def read_plan(path: str | Path, out_root: str | Path | None = None) -> StudyPlan:
    """The plan in ``path`` with its runs under ``out_root`` (default: the out_root it was written for; see
    ``StudyPlan.from_json``); PlanMissing when there is none, PlanError (naming ``path``) when it is not a plan."""
    path = Path(path)
    try:
        st = path.stat()  # follows a symlink: a device behind one is refused unread, as is a huge file
        if not stat.S_ISREG(st.st_mode) or st.st_size > PLAN_MAX_BYTES:
            raise PlanError(f"{path}: not a regular file of at most {PLAN_MAX_BYTES >> 20} MiB: refused unread")
        state = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns, str(out_root))
        if state in _read:
            return _read[state]
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise PlanMissing(f"{path}: no study plan there") from None
    except UnicodeDecodeError as err:
        raise PlanError(f"{path}: not a study plan (not UTF-8 text at byte {err.start})") from None
    except OSError as err:
        raise PlanError(f"{path}: unreadable ({type(err).__name__}: {err.strerror or err})") from None
    try:
        plan = StudyPlan.from_json(text, None if out_root is None else str(out_root))
    except PlanError as err:
        raise PlanError(f"{path}: not a whole study plan: {err}") from None
    if len(_read) >= 16:
        _read.clear()
    _read[state] = plan
    return plan


def load_plan(out_root: str | Path, profile: str, backend: str, overrides: Sequence[str] = ()) -> StudyPlan:
    """The plan of the study (``profile``, ``backend``, ``out_root``, study ``overrides``), checked.

    PlanMissing when it was never written; PlanError when it is unreadable, of another study, or out
    of date (:func:`armrepro.study.expand.plan_inputs` differs). Its runs are those under ``out_root``.
    """
    from armrepro.study.expand import plan_inputs

    path = plan_path(out_root, backend, overrides)
    plan = read_plan(path, out_root)  # the runs beside it, wherever the tree was written (or copied)
    want = (profile, backend, list(overrides))
    got = (plan.profile, plan.backend, list(plan.overrides))
    if got != want:
        raise PlanError(f"{path}: the plan of profile {plan.profile}, backend {plan.backend}, overrides "
                        f"{list(plan.overrides)}, not of profile {profile}, backend {backend}, overrides "
                        f"{list(overrides)}")
    if plan.inputs != plan_inputs():
        raise PlanError(f"{path}: out of date (conf/ or the code that expands a sweep changed since it was "
                        f"written: inputs {plan.inputs}, now {plan_inputs()})")
    return plan


__all__ = ["PLANS_DIR", "PLAN_FILE", "PLAN_MAX_BYTES", "PlanMissing", "load_plan", "path_of", "plan_path",
           "read_plan", "write_plan"]
