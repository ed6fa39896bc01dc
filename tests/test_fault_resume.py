"""Fault injection in training: a kill at every artifact boundary resumes to bit-identical results.

Every file the run driver writes lands by one ``os.replace`` (an atomic rename): those renames
are the artifact boundaries. The test kills the training right before or right after the n-th
rename (a ``BaseException`` the driver never catches, so nothing is cleaned up, as with SIGKILL),
reruns the same training to the end, and compares every result with an uninterrupted run:
curves, weights, the final evaluation's reaches, done.json's results. It also checks that
nothing is left behind (checkpoints, temp files). A kill after seed 0's done.json makes the
batched backend resume seed 1 alone (K = 1), which must not change seed 1's result.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import torch as th
from helpers import curve_without_timing, smoke

from armrepro.config import Config
from armrepro.logs import read_reach_log
from armrepro.runs import layout, load_controller
from armrepro.runs.driver import train_runs
from armrepro.runs.identity import run_dir_of

#: done.json fields that are results (the rest is cost and provenance, e.g. n_seeds_batched)
RESULT_FIELDS = ("config_hash", "code_fingerprint", "run", "condition", "steps", "fraction_success",
                 "ttt_median", "trained")


class SimulatedKill(BaseException):
    """Raised at an artifact boundary; the driver catches no BaseException there."""


class KillAt:
    """``os.replace`` that raises :class:`SimulatedKill` right before or after its n-th call."""

    def __init__(self, n: int, when: str) -> None:
        self.n, self.when, self.calls = n, when, 0
        self.original = os.replace
        self.targets: list[str] = []

    def __call__(self, src: Any, dst: Any) -> None:
        self.calls += 1
        if self.calls == self.n and self.when == "before":
            raise SimulatedKill(f"before rename {self.n} -> {dst}")
        self.original(src, dst)
        self.targets.append(str(dst))
        if self.calls == self.n and self.when == "after":
            raise SimulatedKill(f"after rename {self.n} -> {dst}")


def configs(root: Path, backend: str) -> list[Config]:
    """The smoke condition TD3-HER 100 % under ``root``: 2 seeds (batched) or 1 (sb3)."""
    cfg = smoke("algo=td3", "her=true", "strength=1.0", f"out_root={root}", f"backend={backend}")
    return [replace(cfg, seed=s) for s in ((0, 1) if backend == "batched" else (0,))]


def train(cfgs: list[Config]) -> None:
    """Train ``cfgs`` as the sweep would: the batched seeds together, sb3 seeds one by one."""
    train_runs(cfgs)


def results(cfgs: list[Config]) -> list[dict[str, Any]]:
    """Everything result-like of each run, for bit-level comparison."""
    out = []
    for c in cfgs:
        rd = run_dir_of(c)
        log = read_reach_log(rd / layout.EVAL_LOG_FILE)
        done = json.loads((rd / layout.DONE_FILE).read_text())
        out.append({
            "curve": curve_without_timing(rd),
            "weights": {n: v.clone() for n, v in load_controller(rd).policy.state_dict().items()},
            "reaches": log.reaches,
            "steps": log.steps,
            "done": json.dumps({k: done[k] for k in RESULT_FIELDS}),  # a string: NaN == NaN
        })
    return out


def assert_same(a: list[dict[str, Any]], b: list[dict[str, Any]], what: str) -> None:
    """Bit-identical results of two trainings."""
    for ra, rb in zip(a, b, strict=True):
        pd.testing.assert_frame_equal(ra["curve"], rb["curve"], obj=f"{what}: curve")
        for n, v in ra["weights"].items():
            assert th.equal(v, rb["weights"][n]), f"{what}: weight {n}"
        pd.testing.assert_frame_equal(ra["reaches"], rb["reaches"], obj=f"{what}: reaches")
        pd.testing.assert_frame_equal(ra["steps"], rb["steps"], obj=f"{what}: steps")
        assert ra["done"] == rb["done"], what


def leftovers(root: Path) -> list[Path]:
    """Checkpoints and temp files left in the run tree."""
    return sorted(p for p in root.rglob("*")
                  if p.name == layout.CHECKPOINT_DIR or ".tmp" in p.name)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """Uninterrupted trainings of both backends, and the number of renames each makes."""
    ref: dict[str, Any] = {}
    for backend in ("batched", "sb3"):
        cfgs = configs(tmp_path_factory.mktemp(f"ref-{backend}"), backend)
        counter = KillAt(0, "never")
        mp = pytest.MonkeyPatch()
        mp.setattr(os, "replace", counter)
        try:
            train(cfgs)
        finally:
            mp.undo()
        ref[backend] = {"results": results(cfgs), "renames": counter.targets}
    yield ref


def kill_and_resume(root: Path, backend: str, n: int, when: str, monkeypatch: pytest.MonkeyPatch) -> str:
    """Kill training at rename ``n`` (``when`` = before / after), rerun it; the killed rename's target."""
    cfgs = configs(root, backend)
    killer = KillAt(n, when)
    monkeypatch.setattr(os, "replace", killer)
    with pytest.raises(SimulatedKill) as info:
        train(cfgs)
    monkeypatch.setattr(os, "replace", killer.original)
    train(cfgs)
    return str(info.value)


def check_boundary(reference: dict[str, Any], tmp_path: Path, backend: str, n: int, when: str,
                   monkeypatch: pytest.MonkeyPatch) -> None:
    """One kill at rename ``n``: resumed results equal the reference, nothing left behind."""
    what = kill_and_resume(tmp_path, backend, n, when, monkeypatch)
    assert_same(reference[backend]["results"], results(configs(tmp_path, backend)), f"{backend} {what}")
    assert leftovers(tmp_path) == [], what


#: renames of the batched smoke condition (2 seeds) worth a kill in the fast suite, by the end of
#: the renamed path: (id, path suffix, before/after)
FAST_BATCHED = (
    ("inside-seed1-step0-checkpoint", "seed=1/checkpoints/step_000000000.tmp/seed_state.pt", "after"),
    ("seed0-step200-checkpoint-only", "seed=0/checkpoints/step_000000200", "after"),
    ("before-seed0-model", "seed=0/model.zip", "before"),
    ("after-seed0-final-log", "seed=0/final_eval.mcap", "after"),
    ("seed0-done-seed1-resumes-alone", "seed=0/done.json", "after"),  # K = 1 resume
    ("last-done-leftover-checkpoints", "seed=1/done.json", "after"),
)


def rename_index(reference: dict[str, Any], backend: str, suffix: str) -> int:
    """1-based index of the first rename of the reference training whose target ends with ``suffix``."""
    targets = reference[backend]["renames"]
    hits = [i for i, t in enumerate(targets) if t.endswith(suffix)]
    assert hits, f"no rename ends with {suffix}: {targets}"
    return hits[0] + 1


def test_every_artifact_lands_by_a_rename(reference: dict[str, Any]) -> None:
    """The kill points cover every artifact: each final file was landed by an os.replace, done.json last."""
    for backend in ("batched", "sb3"):
        targets = reference[backend]["renames"]
        root = Path(targets[0]).parent
        files = {str(p) for p in root.iterdir() if p.name != layout.TRAIN_LOG_FILE}  # a log, appended
        assert files <= set(targets), (backend, files - set(targets))
        assert Path(targets[-1]).name == layout.DONE_FILE


@pytest.mark.parametrize("suffix, when", [f[1:] for f in FAST_BATCHED], ids=[f[0] for f in FAST_BATCHED])
def test_batched_kill_resumes_bit_identical(reference: dict[str, Any], tmp_path: Path, suffix: str, when: str,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    check_boundary(reference, tmp_path, "batched", rename_index(reference, "batched", suffix), when, monkeypatch)


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("backend", ["batched", "sb3"])
def test_kill_at_every_boundary_resumes_bit_identical(reference: dict[str, Any], tmp_path: Path, backend: str,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    n_renames = len(reference[backend]["renames"])
    for n in range(1, n_renames + 1):
        for when in ("before", "after"):
            root = tmp_path / f"{n}-{when}"
            check_boundary(reference, root, backend, n, when, monkeypatch)


def test_unreadable_checkpoint_falls_back_to_an_older_one(reference: dict[str, Any], tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Killed after the step-200 checkpoints (step 0 not yet pruned), then one of them garbled:
    the rerun drops it, resumes from step 0 and still ends bit-identical."""
    cfgs = configs(tmp_path, "batched")
    n = rename_index(reference, "batched", "seed=1/checkpoints/step_000000200")
    monkeypatch.setattr(os, "replace", KillAt(n, "after"))
    with pytest.raises(SimulatedKill):
        train(cfgs)
    monkeypatch.undo()
    ckpt = run_dir_of(cfgs[1]) / layout.CHECKPOINT_DIR
    assert sorted(p.name for p in ckpt.iterdir()) == ["step_000000000", "step_000000200"]
    bad = next((ckpt / "step_000000200").glob("*.pt"))
    bad.write_bytes(bad.read_bytes()[: bad.stat().st_size // 2])
    train(cfgs)
    log = (run_dir_of(cfgs[1]) / layout.TRAIN_LOG_FILE).read_text()
    assert "checkpoint at step 200 is unreadable" in log and "resumed from step 0" in log
    assert_same(reference["batched"]["results"], results(cfgs), "garbled checkpoint")
    assert leftovers(tmp_path) == []
