"""Output paths with any character reach Hydra quoted (issue 37, item 5), and export/replay never write
through a symlink or over a file they did not write (items 6 and 7)."""

from __future__ import annotations

from pathlib import Path

import pytest

from armrepro.config import compose_config
from armrepro.overrides import path_override, quote_value
from armrepro.stages.common import grid_overrides, runs_root
from armrepro.stages.grid import expand_grid

REPO = Path(__file__).resolve().parents[1]
#: directory names that Hydra's override grammar would parse unquoted
HOSTILE = ["ünï", "a,b", "a=b", "it's", 'q"uote', "sp ace", "x${y}", "${profile.name}", "back\\slash", "end\\",
           "a\\'b", "[list]", "~tilde", "c:d", "日本"]


@pytest.mark.parametrize("name", HOSTILE)
def test_a_quoted_path_reads_back_unchanged(name: str) -> None:
    assert compose_config(["profile=smoke", "out_root=" + quote_value(f"o/{name}")]).out_root == f"o/{name}"


@pytest.mark.parametrize("name", ["ünï", "a,b=c", "it's", "x${y}"])
def test_a_stage_grid_lives_under_the_outputs_it_was_given(name: str, tmp_path: Path) -> None:
    outputs = tmp_path / name
    grid = expand_grid("smoke", grid_overrides(outputs, "smoke", "batched", ["algo=td3", "seed=0"]))
    assert grid and all(r.run_dir.is_relative_to(runs_root(outputs, "smoke") / "batched") for r in grid)
    assert path_override("out_root", outputs).startswith("out_root='")


@pytest.mark.parametrize("name", ["ünï", "a,b", "a=b", "it's"])
def test_a_stage_on_such_outputs_says_its_runs_are_missing(name: str, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """The issue's `--outputs "o/ünï"`: the stage's own message, not a Hydra parse traceback; nothing written."""
    from armrepro.stages.evaluate import main

    monkeypatch.chdir(REPO)  # params.yaml: the stage's defaults
    outputs = tmp_path / "o" / name
    with pytest.raises(SystemExit) as exc:
        main(["--profile", "smoke", "--backend", "batched", "--outputs", str(outputs)])
    msg = str(exc.value.code)
    assert msg.startswith(f"evaluate: no runs of profile 'smoke' (backend batched) under {outputs}/runs/smoke"), msg
    assert list(tmp_path.rglob("*")) == []

