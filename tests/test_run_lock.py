"""The per-run lock (armrepro.runs.lock, issue 38): one process trains a run; the others say who does.

Unit tests of the lock (acquire, refuse, stale takeover, the no-flock fallback, readers) need no
training. The process tests start smoke runs as the command line does (``python -m armrepro``, a
few seconds each): two processes on one run, a holder killed with SIGKILL, two overlapping sweeps.
"""

from __future__ import annotations

import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import torch as th
from helpers import curve_without_timing, smoke, train_smoke_run, write_study_plan

from armrepro.runs import layout, load_controller, lock, progress
from armrepro.runs.artifacts import CHECKPOINT_COMPLETE
from armrepro.runs.identity import config_hash, run_dir_of
from armrepro.runs.locked import Elsewhere

RESULT_FIELDS = ("config_hash", "code_fingerprint", "run", "condition", "steps", "fraction_success",
                 "ttt_median", "trained")
SMOKE_RUN = ["profile=smoke", "backend=sb3", "algo=ddpg", "her=false", "strength=1.0"]


def dead_pid() -> int:
    """The pid of a process that has ended (and was reaped)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def write_record(run_dir: Path, **fields: Any) -> None:
    """A lock file left behind with ``fields`` over this host's defaults."""
    run_dir.mkdir(parents=True, exist_ok=True)
    rec = {"pid": os.getpid(), "host": socket.gethostname(), "boot_id": lock.boot_id(),
           "started": "2026-01-01T00:00:00Z", **fields}
    lock.lock_path(run_dir).write_text(json.dumps(rec))


# --- the lock itself -----------------------------------------------------------------------------
def test_a_held_lock_records_its_holder_refuses_others_and_is_removed_on_release(tmp_path: Path) -> None:
    rd = tmp_path / "run"
    held = lock.acquire(rd)
    rec = json.loads(lock.lock_path(rd).read_text())
    assert (rec["pid"], rec["host"], rec["boot_id"]) == (os.getpid(), socket.gethostname(), lock.boot_id())
    assert rec["started"].endswith("Z") and held.took_over is None
    assert lock.holder(rd) == held.holder
    with pytest.raises(lock.RunLocked) as err:  # flock is per open file: a second acquire conflicts here too
        lock.acquire(rd, retry_s=0.1)
    assert err.value.holder == held.holder
    assert f"pid {os.getpid()}, host {socket.gethostname()}" in str(err.value)
    held.release()
    held.release()  # once only
    assert not lock.lock_path(rd).exists() and lock.holder(rd) is None
    with lock.acquire(rd) as again:  # free again
        assert again.took_over is None
    assert list(rd.iterdir()) == []


def test_a_reader_neither_creates_a_lock_file_nor_counts_a_leftover_as_a_holder(tmp_path: Path) -> None:
    assert lock.holder(tmp_path / "absent") is None and not (tmp_path / "absent").exists()
    write_record(tmp_path / "run", pid=dead_pid())
    assert lock.holder(tmp_path / "run") is None
    assert lock.locked_runs(tmp_path) == []


@pytest.mark.parametrize("fields, why", [
    ({"pid": None}, "the process is gone"),  # None: a dead pid, filled in below
    ({"boot_id": "another-boot"}, "rebooted since"),
    ({}, "ended without removing it"),  # this live pid, but nobody holds the flock
    ({"host": "elsewhere.example"}, "ended without removing it"),
])
def test_a_leftover_lock_file_is_taken_over_and_says_why(tmp_path: Path, fields: dict[str, Any], why: str) -> None:
    rd = tmp_path / "run"
    if "pid" in fields:
        fields = {"pid": dead_pid()}
    write_record(rd, **fields)
    with lock.acquire(rd) as held:
        old, reason = held.took_over  # type: ignore[misc]
        assert why in reason and old is not None and old.started == "2026-01-01T00:00:00Z"
        rec = json.loads(lock.lock_path(rd).read_text())
        assert rec["pid"] == os.getpid() and why in rec["took_over"]["why"]
    assert not lock.lock_path(rd).exists()


def test_a_lock_held_by_a_killed_process_is_taken_over(tmp_path: Path) -> None:
    rd = tmp_path / "run"
    code = f"from armrepro.runs import lock; lock.acquire({str(rd)!r}); print('held', flush=True); input()"
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "held"
        assert lock.holder(rd) is not None and lock.holder(rd).pid == p.pid  # type: ignore[union-attr]
        with pytest.raises(lock.RunLocked, match=f"pid {p.pid}"):
            lock.acquire(rd, retry_s=0.1)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    assert lock.lock_path(rd).exists() and lock.holder(rd) is None  # the file stays, the kernel freed the flock
    with lock.acquire(rd) as held:
        assert held.took_over is not None and held.took_over[0].pid == p.pid  # type: ignore[union-attr]
        assert held.took_over[1] == "the process is gone"


def test_without_flock_the_record_is_the_lock(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(lock, "fcntl", None)
    rd = tmp_path / "run"
    held = lock.acquire(rd)
    assert not held.flock and lock.holder(rd) == held.holder
    with pytest.raises(lock.RunLocked):  # a live process of this host holds it
        lock.acquire(rd)
    held.release()
    assert lock.holder(rd) is None
    write_record(rd, pid=dead_pid())
    with lock.acquire(rd) as taken:
        assert taken.took_over is not None and taken.took_over[1] == "the process is gone"
    write_record(rd, host="elsewhere.example")
    with pytest.raises(lock.RunLocked, match="host elsewhere.example"):  # another host's: never guessed stale
        lock.acquire(rd)


# --- readers: stages, publish, the sweep summary --------------------------------------------------
def test_stages_refuse_a_locked_run_naming_it(tmp_path: Path) -> None:
    from armrepro.stages.common import runs_root, select_runs
    from armrepro.stages.grid import split_finished
    from armrepro.study.spec import RunSpec

    cfg = smoke(f"out_root={runs_root(tmp_path, 'smoke').as_posix()}", "backend=batched")
    run = RunSpec.of(cfg)
    write_study_plan(tmp_path, "smoke", "batched")
    with lock.acquire(run.run_dir):
        st = split_finished([run])
        assert st.locked and not st.missing and f"pid {os.getpid()}" in st.locked[0][1]
        with pytest.raises(SystemExit) as err:
            select_runs("smoke", tmp_path, False, "evaluate", "batched")
        msg = str(err.value)
        assert "are being trained now" in msg and run.key.relpath in msg and f"pid {os.getpid()}" in msg
    assert not split_finished([run]).locked


def test_publish_refuses_while_a_run_is_being_trained(tmp_path: Path) -> None:
    from armrepro.publish.publish import runs_being_written

    rd = tmp_path / "runs" / "smoke" / "batched" / "algo=td3" / "her=True" / "strength=1.0" / "seed=0"
    assert runs_being_written([tmp_path / "runs"]) == []
    with lock.acquire(rd):
        (problem,) = runs_being_written([tmp_path / "runs", tmp_path / "absent"])
        assert problem.startswith("1 run(s) are being trained now") and rd.as_posix() in problem
    assert runs_being_written([tmp_path / "runs"]) == []


def test_the_sweep_summary_counts_runs_held_elsewhere(tmp_path: Path) -> None:
    from armrepro.runs.progress import JobPlan, SweepProgress

    markers = tmp_path / "markers"
    markers.mkdir()
    r0, r1, r2 = (tmp_path.resolve() / f"r{i}" for i in range(3))
    (r2).mkdir()
    (r2 / layout.DONE_FILE).write_text("{}")  # not finished for hash h2 (no fingerprint): unfinished
    progress.reset_elsewhere()
    progress._job = (markers, 0)
    progress.note_elsewhere([Elsewhere(r1, "h1", 1, None), Elsewhere(r2, "h2", 2, None)])
    progress._job = None
    assert [d["run_dir"] for d in progress.elsewhere_in(markers)] == [str(r1), str(r2)]
    (markers / "job_0.start").write_text("1")
    (markers / "job_0.end").write_text("COMPLETED")
    buf = io.StringIO()
    thread = threading.Thread(target=lambda: None)
    thread.start()
    cb = SweepProgress()
    cb.markers = str(markers)
    cb._parent_state = {"plans": [JobPlan(0, "A", [r0, r1, r2], ["h0", "h1", "h2"], 400, 1.0, [True, False, False],
                                          [0, 0, 0])],
                        "t0": time.perf_counter(), "stop": threading.Event(), "stream": buf, "done_reported": set(),
                        "n_parallel": 1, "closed": False, "thread": thread}
    cb._close("finished")
    assert buf.getvalue() == ("[armrepro] sweep finished: 1/3 runs done (0 trained, 1 finished earlier), "
                              "2 running elsewhere, none failed, wall time 0s\n")
    assert [d["run_dir"] for d in progress.unfinished_elsewhere()] == [str(r1), str(r2)]
    progress.reset_elsewhere()
    assert progress.unfinished_elsewhere() == []


# --- processes training smoke runs ----------------------------------------------------------------
def armrepro(cwd: Path, *args: str) -> subprocess.Popen[str]:
    """``python -m armrepro args`` started in ``cwd`` (stderr captured)."""
    return subprocess.Popen([sys.executable, "-m", "armrepro", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for(path: Path, proc: subprocess.Popen[str], timeout_s: float = 120) -> None:
    """Until ``path`` (a glob pattern) exists, e.g. the lock file; fails if ``proc`` ends first."""
    t0 = time.monotonic()
    while not list(Path(path.anchor).glob(str(path.relative_to(path.anchor)))):
        assert proc.poll() is None, f"ended before {path} appeared:\n{proc.communicate()[1]}"
        assert time.monotonic() - t0 < timeout_s, f"{path} did not appear"
        time.sleep(0.05)


def results_of(run_dirs: list[Path]) -> list[dict[str, Any]]:
    """What must be bit-identical between two trainings of each run: curve, weights, done.json's results."""
    out = []
    for rd in run_dirs:
        done = json.loads((rd / layout.DONE_FILE).read_text())
        out.append({"curve": curve_without_timing(rd), "weights": load_controller(rd).policy.state_dict(),
                    "done": json.dumps({k: done[k] for k in RESULT_FIELDS})})
    return out


def assert_same(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    """Bit-identical results, run by run."""
    for ra, rb in zip(a, b, strict=True):
        pd.testing.assert_frame_equal(ra["curve"], rb["curve"])
        assert ra["weights"].keys() == rb["weights"].keys()
        for n, v in ra["weights"].items():
            assert th.equal(v, rb["weights"][n]), n
        assert ra["done"] == rb["done"]


def test_two_processes_on_one_run_train_it_once(tmp_path: Path) -> None:
    """A holds the run (a 2000-step smoke run, ~10 s); B, started meanwhile, says so and exits 3."""
    args = [*SMOKE_RUN, "seed=0", f"out_root={tmp_path / 'runs'}", "profile.total_timesteps=2000"]
    rd = run_dir_of(smoke(*args[1:]))
    a = armrepro(tmp_path, *args)
    wait_for(lock.lock_path(rd), a)
    b = armrepro(tmp_path, *args)
    err_b = b.communicate(timeout=300)[1]
    err_a = a.communicate(timeout=300)[1]
    assert a.returncode == 0, err_a
    assert b.returncode == 3, err_b
    assert f"seed 0 is being trained by another process (pid {a.pid}, host {socket.gethostname()}); skipped" in err_b
    assert "1 run(s) were being trained by another process and are still unfinished" in err_b
    assert "training " not in err_b and "training ddpg" in err_a
    assert (rd / layout.TRAIN_LOG_FILE).read_text().count("new run") == 1
    assert (rd / layout.DONE_FILE).is_file() and not lock.lock_path(rd).exists()


def test_a_run_whose_trainer_was_killed_is_taken_over_by_the_next_sweep(tmp_path: Path) -> None:
    """SIGKILL while training leaves the lock file; the next sweep takes it over, resumes and finishes."""
    args = [*SMOKE_RUN, "seed=0", f"out_root={tmp_path / 'runs'}", "profile.total_timesteps=2000"]
    rd = run_dir_of(smoke(*args[1:]))
    a = armrepro(tmp_path, *args)
    wait_for(rd / layout.CHECKPOINT_DIR / "step_*" / CHECKPOINT_COMPLETE, a)  # training, one checkpoint written
    a.send_signal(signal.SIGKILL)
    a.communicate(timeout=60)
    assert lock.read_record(lock.lock_path(rd)).pid == a.pid  # type: ignore[union-attr]
    b = armrepro(tmp_path, "-m", "hydra/launcher=basic", *args)
    err = b.communicate(timeout=300)[1]
    assert b.returncode == 0, err
    assert f"seed 0: took over a stale run lock (pid {a.pid}, host {socket.gethostname()}" in err
    assert "the process is gone" in err and "resumed from step" in (rd / layout.TRAIN_LOG_FILE).read_text()
    assert "sweep finished: 1/1 runs done (1 trained, 0 finished earlier), none failed" in err
    assert (rd / layout.DONE_FILE).is_file() and not lock.lock_path(rd).exists()


@pytest.mark.slow
def test_overlapping_sweeps_train_every_run_once_as_one_sweep_would(tmp_path: Path) -> None:
    """Sweeps over seeds 0,1,2 and 2,1,0 at once: each run is trained by exactly one of them,
    bit-identical to the runs of one sweep alone (here: the driver in this process); each sweep
    names what it did not train (already done, or held by the other). 31-54 s on 2 busy cores: slow."""
    sweep = ["-m", "hydra/launcher=basic", *SMOKE_RUN]
    a = armrepro(tmp_path, *sweep, "seed=0,1,2", f"out_root={tmp_path / 'runs'}")
    b = armrepro(tmp_path, *sweep, "seed=2,1,0", f"out_root={tmp_path / 'runs'}")
    errs = [p.communicate(timeout=600)[1] for p in (a, b)]
    for p, err in zip((a, b), errs):
        assert p.returncode in (0, 3), err  # 3: it skipped a run the other had not finished when it ended
        assert (p.returncode == 3) == ("still unfinished" in err), err
    dirs = [run_dir_of(smoke(*SMOKE_RUN[1:], f"seed={s}", f"out_root={tmp_path / 'runs'}")) for s in range(3)]
    for s, rd in enumerate(dirs):
        trained = [err.count(f"training ddpg her=false strength=1.0 seed={s} ") for err in errs[:2]]
        assert sum(trained) == 1, (s, trained)
        assert (rd / layout.TRAIN_LOG_FILE).read_text().count("new run") == 1
        assert not lock.lock_path(rd).exists()
        loser = errs[trained.index(0)]  # the sweep that did not train it says why
        assert (f"seed={s}, already done" in loser
                or f"seed {s} is being trained by another process" in loser), loser
    ref_dirs = [train_smoke_run(tmp_path / "ref", *SMOKE_RUN[1:], f"seed={s}") for s in range(3)]
    assert_same(results_of(dirs), results_of(ref_dirs))
    assert config_hash(smoke(*SMOKE_RUN[1:], "seed=0")) == json.loads((dirs[0] / layout.DONE_FILE).read_text())[
        "config_hash"]


def test_a_batched_condition_locks_every_seed_and_a_single_seed_job_of_it_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The seed=0 job of a batched condition holds both seeds; training seed 1 alone meanwhile is refused."""
    from armrepro.runs.driver import condition_configs
    from armrepro.runs.locked import train_locked

    args = ["profile=smoke", "algo=td3", "her=true", "strength=1.0", "backend=batched",
            f"out_root={tmp_path / 'runs'}", "profile.total_timesteps=2000"]
    cfgs = condition_configs(smoke(*args[1:]))
    dirs = [run_dir_of(c) for c in cfgs]
    a = armrepro(tmp_path, "-m", "hydra/launcher=basic", *args, "seed=0")  # a sweep's seed=0 job: both seeds
    for rd in dirs:
        wait_for(lock.lock_path(rd), a)
    results, held = train_locked([cfgs[1]])
    assert results == [] and [(e.seed, e.holder.pid) for e in held] == [(1, a.pid)]  # type: ignore[union-attr]
    assert f"seed 1 is being trained by another process (pid {a.pid}," in capsys.readouterr().err
    err = a.communicate(timeout=300)[1]
    assert a.returncode == 0, err
    assert "seeds 0, 1 (batched, 2 seeds together" in err
    results, held = train_locked(cfgs)  # finished now: skipped under the lock, nothing held
    assert len(results) == 2 and held == [] and not any(lock.lock_path(rd).exists() for rd in dirs)


def test_a_run_with_a_checkpoint_says_it_resumes_from_its_step(tmp_path: Path) -> None:
    """The line said before training: ``resuming ... from step N``, the newest step every unfinished run has."""
    from armrepro.runs.identity import code_fingerprint
    from armrepro.runs.locked import resume_note

    cfgs = [smoke(*SMOKE_RUN[1:], f"seed={s}", f"out_root={tmp_path}") for s in (0, 1)]
    dirs = [run_dir_of(c) for c in cfgs]
    assert resume_note(cfgs, dirs) is None  # nothing there: a new run
    for c, rd, steps in zip(cfgs, dirs, ([100, 200], [100])):
        for step in steps:
            ck = rd / layout.CHECKPOINT_DIR / f"step_{step}"
            ck.mkdir(parents=True)
            (ck / CHECKPOINT_COMPLETE).write_text(f"{config_hash(c)}.{code_fingerprint()['id']}")
    assert resume_note(cfgs, dirs) == (f"resuming ddpg her=false strength=1.0 seeds 0, 1 from step 100 of 400 (its "
                                       f"last checkpoint) -> {dirs[0].parent}")
    assert resume_note(cfgs[:1], dirs[:1]).startswith("resuming ddpg her=false strength=1.0 seed 0 from step 200 ")
