"""Every DVC stage depends on every armrepro file its command imports, so no code change is missed."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"

PROBE = """
import importlib, json, sys
importlib.import_module(sys.argv[1])
mods = [m for m in list(sys.modules) if m == "armrepro" or m.startswith("armrepro.")]
print(json.dumps(sorted({getattr(sys.modules[m], "__file__", None) or "" for m in mods})))
"""


def _stage_modules() -> dict[str, str]:
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    out = {}
    for name, st in stages.items():
        m = re.search(r"python -m ([\w.]+)", st["cmd"])
        assert m, f"stage {name}: no 'python -m <module>' in its cmd"
        out[name] = m.group(1)
    return out


def test_every_stage_runs_a_module():
    assert set(_stage_modules()) >= {"train", "evaluate", "shrink-target", "coactivation", "report"}


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("stage", sorted(_stage_modules()))
def test_stage_deps_cover_every_imported_armrepro_file(stage):
    st = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"][stage]
    module = _stage_modules()[stage]
    # stage modules import their heavy parts lazily, inside the functions that run per run:
    # import those too, as the stage does when it runs
    extra = {"armrepro": ["armrepro.runs.driver", "armrepro.runs.backends", "armrepro.batched.trainer",
                          "armrepro.rl.build", "armrepro.rl.checkpoint"],
             "armrepro.stages.evaluate": ["armrepro.runs.controller", "armrepro.rl.build"],
             "armrepro.stages.shrink_target": ["armrepro.runs.controller", "armrepro.rl.build"],
             "armrepro.stages.backend_compare": ["armrepro.runs.controller", "armrepro.rl.build"],
             "armrepro.stages.robustness": ["armrepro.runs.controller", "armrepro.rl.build",
                                            "armrepro.batched.evaluation"],
             "armrepro.stages.train_reference": ["armrepro"]}
    files: set[str] = set()
    for m in [module, *extra.get(module, [])]:
        target = "armrepro.__main__" if m == "armrepro" else m
        res = subprocess.run([sys.executable, "-c", PROBE, target], capture_output=True, text=True, timeout=300,
                             cwd=REPO, check=True)
        files |= set(json.loads(res.stdout.strip().splitlines()[-1]))
    assert len([f for f in files if f.startswith(str(SRC))]) > 10, "the probe found no armrepro modules"
    deps = [(REPO / d).resolve() for d in st["deps"] if d.startswith("src/")]
    uncovered = []
    for f in sorted(files):
        p = Path(f).resolve()
        if not f or SRC not in p.parents:
            continue
        if p == SRC / "armrepro" / "__init__.py":
            continue  # the package marker: version string only
        if not any(p == d or d in p.parents for d in deps):
            uncovered.append(p.relative_to(REPO).as_posix())
    assert not uncovered, f"stage {stage} imports files its deps do not list: {uncovered}"
