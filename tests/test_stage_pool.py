"""The stages' process pools: results in order, and no worker outlives a killed stage."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from armrepro.stages.common import map_runs, spawn_map

REPO = Path(__file__).resolve().parents[1]


def _square(x: int) -> int:
    return x * x


def test_pools_return_results_in_the_order_of_the_items() -> None:
    assert spawn_map(_square, [3, 1, 2], 2, "test") == [9, 1, 4]
    assert map_runs(_square, [3, 1, 2], 2, "test") == [9, 1, 4]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (ended, not yet reaped by init) is not alive
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return True


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
@pytest.mark.parametrize("pool", ["spawn_map", "map_runs"])
def test_workers_end_when_the_stage_is_killed(tmp_path: Path, pool: str) -> None:
    # a stage whose two workers write their pid, then would work for a minute on each of 4 items
    (tmp_path / "slow_task.py").write_text(textwrap.dedent(f"""
        import os, time
        from pathlib import Path
        def work(i):
            Path({str(tmp_path)!r}, f"worker-{{os.getpid()}}").write_text(str(i))
            time.sleep(60)
            return i
    """))
    script = (f"import sys; sys.path.insert(0, {str(tmp_path)!r}); import slow_task; "
              f"from armrepro.stages.common import {pool}; {pool}(slow_task.work, range(4), 2, 'test')")
    stage = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("worker-*"))) < 2:
            assert time.monotonic() < deadline and stage.poll() is None, "the workers did not start"
            time.sleep(0.2)
        workers = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
        assert all(_alive(pid) for pid in workers)
        stage.send_signal(signal.SIGKILL)  # no cleanup in the stage: only the workers' own watch can end them
        stage.wait(10)
        deadline = time.monotonic() + 15
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = [pid for pid in workers if _alive(pid)]
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        assert not left, f"workers {left} outlived their stage"
        # and none went on to the items still queued to it
        assert len(list(tmp_path.glob("worker-*"))) == 2
    finally:
        if stage.poll() is None:
            stage.kill()
