"""One default backend (batched) for training, export, replay and the stages; a single run trains its own seed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hydra.core.global_hydra import GlobalHydra

from armrepro.__main__ import configs_to_train, precheck
from armrepro.cli.primary import default_backend
from armrepro.config import Backend, compose_config
from armrepro.controllers.named_run import run_parser

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _no_global_hydra():
    yield
    GlobalHydra.instance().clear()


def _cli(module: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, check=False)


def test_every_default_is_batched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert compose_config([]).backend == Backend.batched == default_backend()
    assert yaml.safe_load((ROOT / "params.yaml").read_text())["backend"] == default_backend()
    monkeypatch.chdir(tmp_path)  # no params.yaml: export / replay fall back to training's default
    assert run_parser("replay", "").parse_args(["--seed", "0"]).backend == "batched"
    assert compose_config(["backend=sb3"]).backend == Backend.sb3  # one override away


def test_help_shows_the_batched_default(tmp_path: Path) -> None:
    res = _cli("armrepro", ["--help"], tmp_path)
    assert res.returncode == 0 and "  backend: batched" in res.stdout.splitlines(), res.stdout


def test_a_single_run_trains_its_own_seed_and_a_sweep_one_job_per_condition() -> None:
    c = compose_config(["seed=3"])  # quick profile: 4 seeds per condition
    assert precheck(["seed=3"]) is None
    assert [x.seed for x in configs_to_train(c, multirun=False)] == [3]
    assert configs_to_train(c, multirun=True) == []  # in a sweep, seed 0's job trains it
    assert [x.seed for x in configs_to_train(compose_config(["seed=0"]), multirun=True)] == [0, 1, 2, 3]
    sb3 = compose_config(["backend=sb3", "seed=3"])
    assert configs_to_train(sb3, multirun=True) == [sb3] == configs_to_train(sb3, multirun=False)


@pytest.mark.timeout(600)
def test_a_bare_single_run_then_export_by_fields_with_no_flags(tmp_path: Path) -> None:
    res = _cli("armrepro", ["profile=smoke", "algo=td3", "her=true", "strength=1.0", "seed=1"], tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    runs = tmp_path / "outputs/runs/smoke/batched/algo=td3/her=True/strength=1.0"
    assert "training td3 her=true strength=1.0 seed=1 (batched, smoke profile)" in res.stderr
    assert (runs / "seed=1/done.json").is_file() and not (runs / "seed=0").exists()  # seed 1 alone
    res = _cli("armrepro", ["profile=smoke", "algo=td3", "her=true", "strength=1.0"], tmp_path)
    assert res.returncode == 0 and (runs / "seed=0/done.json").is_file(), res.stderr[-3000:]
    exp = _cli("armrepro.controllers.export", ["--algo", "td3", "--her", "true", "--strength", "1", "--seed", "0",
                                   "--profile", "smoke"], tmp_path)
    assert exp.returncode == 0, exp.stderr[-3000:]
    assert (tmp_path / "outputs/exports/smoke/batched/algo=td3/her=True/strength=1.0/seed=0/actor.onnx").is_file()
