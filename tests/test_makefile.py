"""The Makefile: `make help` lists the targets; `make check-torch` says what to do with a CUDA build of torch."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")


def _make(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    import os

    return subprocess.run(["make", "--no-print-directory", "-C", str(ROOT), *args], capture_output=True, text=True,
                          timeout=120, check=False, env={**os.environ, **(env or {})})


def test_make_help_lists_every_target() -> None:
    res = _make("help")
    assert res.returncode == 0, res.stderr
    listed = re.findall(r"^  make (\S+)\s+\S", res.stdout, flags=re.MULTILINE)
    phony = (ROOT / "Makefile").read_text().split(".PHONY:", 1)[1].splitlines()[0].split()
    assert {"run", "test"} <= set(listed) and sorted(listed) == sorted(phony)


def test_check_torch_says_what_to_do_with_a_cuda_build(tmp_path: Path) -> None:
    bin_dir = str(Path(sys.executable).parent)
    assert _make("check-torch", f"BIN={bin_dir}").returncode == 0  # this venv: the CPU build
    fake = tmp_path / "torch"
    fake.mkdir()
    (fake / "__init__.py").write_text('__version__ = "2.13.0+cu121"\nclass version:\n    cuda = "12.1"\n')
    res = _make("check-torch", f"BIN={bin_dir}", env={"PYTHONPATH": str(tmp_path)})
    assert res.returncode != 0 and "Traceback" not in res.stderr
    assert "has the CUDA 12.1 build of torch 2.13.0+cu121" in res.stderr
    assert (f"{bin_dir}/python -m pip install --force-reinstall --no-deps torch==2.13.0 --index-url "
            "https://download.pytorch.org/whl/cpu") in res.stderr
    ok = _make("check-torch", f"BIN={bin_dir}", "ALLOW_CUDA_TORCH=1", env={"PYTHONPATH": str(tmp_path)})
    assert ok.returncode == 0
