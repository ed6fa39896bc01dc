"""DVC on a fresh clone (issue 36, "a clean fresh-clone DVC"): what `make status` and `make dry` say is short and
true, and what plain DVC says there is pinned, so a DVC that fixes its dry run shows up here.

A fresh clone has no ``dvc.lock`` and no outputs: nothing has run, so every stage of ``dvc.yaml`` will. The
clone is of this repository's committed HEAD (``git clone``), in ``tmp_path``; DVC is this venv's.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
pytestmark = [pytest.mark.skipif(shutil.which("git") is None or shutil.which("make") is None, reason="needs git, make"),
              pytest.mark.skipif(not (ROOT / ".git").exists(), reason="not a git checkout")]
pytest.importorskip("dvc", reason="needs DVC (the pipeline extra of pyproject.toml)")
ENV = {**os.environ, "DVC_NO_ANALYTICS": "1", "PATH": f"{BIN}:{os.environ['PATH']}"}


@pytest.fixture(scope="module")
def clone(tmp_path_factory: pytest.TempPathFactory) -> Path:
    dst = tmp_path_factory.mktemp("fresh") / "clone"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(dst)], check=True, timeout=120, capture_output=True)
    assert not (dst / "dvc.lock").exists()
    return dst


def _run(clone: Path, *cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(cmd), cwd=clone, env=ENV, capture_output=True, text=True, timeout=120, check=False)


def _stages(clone: Path) -> list[str]:
    return list(yaml.safe_load((clone / "dvc.yaml").read_text())["stages"])


@pytest.mark.timeout(300)
def test_make_status_and_dry_are_short_and_true_on_a_fresh_clone(clone: Path) -> None:
    stages = _stages(clone)
    status = _run(clone, "make", "--no-print-directory", "status", f"BIN={BIN}")
    assert status.returncode == 0, status.stderr
    assert status.stdout == (f"no dvc.lock: nothing has run here, so dvc repro runs all {len(stages)} stages of "
                             "dvc.yaml (make dry lists their commands)\n")
    dry = _run(clone, "make", "--no-print-directory", "dry", f"BIN={BIN}")
    assert dry.returncode == 0, dry.stderr[-3000:]
    assert re.findall(r"^Running stage '([a-z-]+)':$", dry.stdout, flags=re.MULTILINE) == stages  # in dvc.yaml order
    assert "> python -m armrepro -m profile=quick backend=batched" in dry.stdout
    # DVC's own short answer agrees: not up to date (exit 1), nothing printed
    quiet = _run(clone, sys.executable, "-m", "dvc", "status", "--quiet")
    assert quiet.returncode == 1 and quiet.stdout == ""
    # nothing was run or written: the clone is as git left it
    assert _run(clone, "git", "status", "--porcelain").stdout == ""
    assert sorted(p.name for p in (clone / "outputs").iterdir()) == ["README.md"]


@pytest.mark.timeout(300)
def test_plain_dvc_on_a_fresh_clone_is_what_docs_pipeline_md_says(clone: Path) -> None:
    """Plain `dvc status` calls every dependency "modified" (no lock to compare with), and plain
    `dvc repro --dry` fails at the first stage whose input an earlier stage makes (DVC hashes that missing
    input in its run-cache probe, treeverse/dvc#9818). When this test fails because the dry run passes, drop
    `--force` from `make dry` and update docs/pipeline.md."""
    status = _run(clone, sys.executable, "-m", "dvc", "status")
    assert status.returncode == 0, status.stderr
    assert [ln.rstrip(":") for ln in status.stdout.splitlines() if not ln.startswith("\t")] == _stages(clone)
    dry = _run(clone, sys.executable, "-m", "dvc", "repro", "--dry")
    assert dry.returncode != 0 and "failed to reproduce 'backend-compare'" in dry.stderr, dry.stderr[-2000:]
    assert "No such file or directory" in dry.stderr and "outputs/runs/quick-reference" in dry.stderr
    assert "pipeline.md" in (ROOT / "Makefile").read_text() and "9818" in (ROOT / "docs" / "pipeline.md").read_text()


@pytest.mark.timeout(300)
def test_plain_dvc_dry_run_fails_on_any_two_stage_chain(tmp_path: Path) -> None:
    """The cause is DVC's, not this repository's: the smallest pipeline with one stage reading another's
    output (a persistent, uncached directory, as ``train``'s runs) fails ``dvc repro --dry`` the same way on a
    fresh repository, and succeeds once the first stage has run. So no file of this repository can make a
    fresh clone's plain dry run pass; ``make dry`` (``--force``) lists the commands instead."""
    repo = tmp_path / "chain"
    repo.mkdir()
    assert _run(repo, "git", "init", "-q").returncode == 0
    assert _run(repo, sys.executable, "-m", "dvc", "init", "-q").returncode == 0
    (repo / "src.txt").write_text("a\n")
    (repo / "dvc.yaml").write_text(yaml.safe_dump({"stages": {
        "produce": {"cmd": "mkdir -p data && cp src.txt data/f.txt", "deps": ["src.txt"],
                    "outs": [{"data": {"persist": True, "cache": False}}]},
        "consume": {"cmd": "cp data/f.txt r.txt", "deps": ["data"], "outs": [{"r.txt": {"cache": False}}]}}},
        sort_keys=False))
    dry = _run(repo, sys.executable, "-m", "dvc", "repro", "--dry")
    assert dry.returncode != 0 and "failed to reproduce 'consume'" in dry.stderr
    assert "No such file or directory" in dry.stderr and str(repo / "data") in dry.stderr
    assert _run(repo, sys.executable, "-m", "dvc", "repro", "--dry", "--force").returncode == 0  # make dry's way
    assert _run(repo, sys.executable, "-m", "dvc", "repro", "produce").returncode == 0
    again = _run(repo, sys.executable, "-m", "dvc", "repro", "--dry")
    assert again.returncode == 0 and "Running stage 'consume'" in again.stdout, again.stderr[-2000:]
