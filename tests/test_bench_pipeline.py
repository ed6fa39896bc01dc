"""The pure pieces of benchmarks/bench_pipeline.py: LPT schedule, FLOP counts, dvc.yaml rendering (nothing timed)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def bp():
    sys.path.insert(0, str(BENCH))
    return importlib.import_module("bench_pipeline")


def test_lpt_longest_first_to_least_loaded(bp):
    # 5 -> core 0; 4 -> core 1; 3 -> core 1 (7); 3 -> core 0 (8); 3 -> core 1 (10): LPT's 10, not the optimum 9
    loads = bp.lpt_loads([3, 5, 3, 4, 3], 2)
    assert loads == [8, 10]
    assert max(loads) == 10 and bp.idle_at_end(loads) == 2


def test_lpt_more_cores_than_jobs_and_even_split(bp):
    assert bp.lpt_loads([7, 1], 3) == [7, 1, 0]
    assert bp.idle_at_end([7, 1, 0]) == 13
    assert bp.lpt_loads([2, 2, 2, 2], 2) == [4, 4]
    assert bp.idle_at_end([4, 4]) == 0


def test_actor_forward_flops(bp):
    assert bp.mlp_flops([8, 64, 64, 6]) == 2 * (8 * 64 + 64 * 64 + 64 * 6) == 9984


def test_updates_per_seed_skip_the_warm_up_phase(bp):
    assert bp.updates_per_seed(100_000, 100, 100, 100) == 999 * 100  # TD3: no phase at step 100 (100 > 100 false)
    assert bp.updates_per_seed(100_000, 100, 50, 0) == 1000 * 50  # DDPG: no warm-up
    assert bp.updates_per_seed(1000, 100, 10, 150) == 9 * 10  # first phase at step 200


def test_condition_flops(bp):
    # 32 seeds x (3.2 MFLOP / 32 seeds x 10 updates + (5 + 2) actor forwards x 100 FLOP)
    assert bp.condition_flops(3.2e6, 32, 32, 10, 5, 2, 100.0) == 32 * (1e5 * 10 + 7 * 100)
    # per seed of the batched update: 16 seeds cost half of a 32-seed update's FLOP
    assert bp.condition_flops(3.2e6, 32, 16, 1, 0, 0, 0.0) == 1.6e6


def test_floor_seconds_per_algorithm_roof(bp):
    assert bp.floor_seconds({"td3": 4e9, "ddpg": 2e9}, {"td3": 1e9, "ddpg": 2e9}, 2) == 2.5


def test_render_cmd_as_dvc(bp):
    params = {"profile": "smoke", "pipeline": {"keep-stale": False},
              "workers": {"jobs": 2}, "shrink_target": {"n-reaches": 4, "radii": [0.075, 0.05], "flag": True,
                                                        "off": False}}
    cmd = "python -m x --profile ${profile} keep_stale=${pipeline.keep-stale} ${workers} ${shrink_target}"
    assert bp.render_cmd(cmd, params) == ("python -m x --profile smoke keep_stale=false --jobs 2 "
                                          "--n-reaches 4 --radii 0.075 0.05 --flag")


def test_every_stage_command_renders_from_the_repo_files(bp):
    params, cmds = bp.stage_commands("smoke", "batched")
    assert params["profile"] == "smoke" and set(cmds) == set(bp.STAGES)
    assert cmds["train"][1:] == ["-m", "armrepro", "-m", "profile=smoke", "backend=batched", "keep_stale=false"]
    assert all("${" not in " ".join(c) for c in cmds.values())


def test_stage_seconds_from_dvc_output(bp):
    # each stage lasts from its "Running stage" line to the next one's; the last one to the end
    events = [(0.0, "Verifying data sources"), (1.0, "Running stage 'train':"), (3.0, "> python -m armrepro"),
              (11.0, "Running stage 'evaluate':"), (14.5, "Running stage 'report':"), (15.0, "Updating lock file")]
    assert bp.stage_seconds(events, end=16.0) == {"train": 10.0, "evaluate": 3.5, "report": 1.5}
    assert bp.stage_seconds([(0.0, "Stage 'train' didn't change, skipping")], end=2.0) == {}
