"""The one expansion of a sweep (study.sweep) agrees with Hydra's own; --plan prints a sweep's runs and writes nothing."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest

from armrepro.study import plan, sweep

SRC = Path(__file__).resolve().parents[1] / "src"

CASES = [
    ["algo=td3,ddpg", "her='\"false\",\"true\"'", "strength=0.5,1.0", "seed=range(0,3)"],
    ["algo=td3,ddpg", "seed=range(0,2)", "algo=ddpg", "env.target_radius=0.05"],  # a later value replaces the axis
    ["seed=choice(3,1)", "+extra=1", "strength=1.0"],
    [],
]


@pytest.mark.parametrize("overrides", CASES)
def test_split_jobs_is_hydras_basic_sweeper(overrides: list[str]) -> None:
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper  # the reference, in the test only
    from hydra.core.override_parser.overrides_parser import OverridesParser

    hydra = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(overrides), None)[0]
    assert sweep.split_jobs(overrides) == hydra


def test_an_interval_sweep_is_refused_as_by_the_basic_sweeper() -> None:
    with pytest.raises(ValueError, match="intervals"):
        sweep.split_jobs(["algo.tau=interval(0,1)"])


@pytest.mark.parametrize("argv", [["-m", "algo=td3", "--cfg", "job"], ["--info"], ["-h"], ["seed=3", "-cn", "x"],
                                  ["--multirun", "--resolve", "-p", "algo", "a=b"]])
def test_hydra_flags_are_parsed_as_hydra_parses_them(argv: list[str]) -> None:
    from hydra._internal.utils import get_args_parser

    ours = {k: v for k, v in vars(sweep.hydra_flags(argv)).items() if k != "version"}  # Hydra: an action that exits
    assert ours == vars(get_args_parser().parse_args(argv))


def test_no_module_imports_hydras_private_api() -> None:
    hits = [str(p.relative_to(SRC)) for p in (SRC / "armrepro").rglob("*.py") if "hydra._internal" in p.read_text()]
    assert hits == []


def test_plan_prints_the_sweeps_runs_and_cost_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "runs"
    text = io.StringIO()
    assert plan.show(["-m", "profile=smoke", "algo=td3", "backend=batched", f"out_root={out}"], text) == 0
    lines = text.getvalue().splitlines()
    # smoke: 2 HER x 2 strengths x its seeds; batched: each condition's seeds are one job (seed 0's)
    assert lines[-1].startswith("plan: ") and "to train" in lines[-1] and "estimated" in lines[-1]
    assert sum(1 for line in lines if line.startswith("#")) == 4 and all("K=" in l for l in lines[:-1])
    assert not out.exists()


def test_plan_flag_on_the_command_line(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "armrepro", "--plan", "profile=smoke", "algo=ddpg", "her=true",
                        f"out_root={tmp_path / 'o'}"], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert "plan: 1 jobs, 1 runs (0 finished, 1 to train)" in r.stdout and not (tmp_path / "o").exists()
    bad = subprocess.run([sys.executable, "-m", "armrepro", "--plan", "-m", "algo=td4"], capture_output=True,
                         text=True, check=False)
    assert bad.returncode == 1 and "did you mean" in bad.stderr
