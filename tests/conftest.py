"""Fixtures shared by several test modules (plain helpers are in helpers.py)."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import train_smoke_run


@pytest.fixture(scope="session")
def smoke_her_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One finished smoke-profile run per algorithm ("ddpg", "td3"), HER on: {algo: run directory}.

    Shared by the export and replay tests; tests must not change or remove what training wrote. The
    runs lie in an ``outputs/runs/smoke`` tree, so replay and export write beside it by default
    (``outputs/replays``, ``outputs/exports``).
    """
    root = tmp_path_factory.mktemp("smoke_her_runs") / "outputs" / "runs" / "smoke"
    return {algo: train_smoke_run(root, f"algo={algo}", "her=true") for algo in ("ddpg", "td3")}


@pytest.fixture
def hydra_state() -> Iterator[None]:
    """Undo what the in-process Hydra app leaves: its logging handlers and the global Hydra."""
    from hydra.core.global_hydra import GlobalHydra

    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)
    GlobalHydra.instance().clear()
