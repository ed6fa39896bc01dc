"""Sweep progress: the ETA and line formatting, the sweep's job list, the run-tree poll, the callback's pickling."""

from __future__ import annotations

import io
import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode

from armrepro.config import compose_config
from armrepro.runs import layout
from armrepro.runs.identity import code_fingerprint, config_hash
from armrepro.runs.progress import (
    JobPlan,
    SweepProgress,
    _ClearLineStream,
    curve_step,
    estimate_seconds,
    eta_seconds,
    fit_line,
    format_duration,
    plan_jobs,
    status_line,
    sweep_job_overrides,
)

ROOT = Path(__file__).resolve().parents[1]


# --- pure numbers -------------------------------------------------------------------------------
def test_eta_is_work_left_over_the_measured_rate() -> None:
    # two equal jobs, one done in 100 s (the other not started): 100 s left at that rate
    assert eta_seconds([1.0, 1.0], [1.0, 0.0], [0.0, 0.0], 100.0, n_parallel=1) == pytest.approx(100.0)
    # the cost weights matter: the job left costs 3x the one done
    assert eta_seconds([1.0, 3.0], [1.0, 0.0], [0.0, 0.0], 100.0) == pytest.approx(300.0)
    # progress made before the sweep (a resumed run) is not speed measured in it
    assert eta_seconds([1.0, 1.0], [1.0, 0.5], [0.0, 0.5], 100.0) == pytest.approx(50.0)


def test_eta_is_never_below_the_largest_job_alone_on_one_worker() -> None:
    # 2 workers finished 2 small jobs (cost 1 each) in 100 s: rate 0.02/s, one worker 0.01/s;
    # a job of cost 4 left takes 400 s on one worker although the total rate says 200 s
    assert eta_seconds([1.0, 1.0, 4.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0], 100.0, n_parallel=2) == pytest.approx(400.0)


def test_eta_edges() -> None:
    assert eta_seconds([1.0], [0.0], [0.0], 10.0) is None  # no progress measured yet
    assert eta_seconds([1.0], [1.0], [0.0], 0.0) == 0.0  # nothing left
    assert eta_seconds([0.0, 0.0], [1.0, 0.0], [0.0, 0.0], 60.0) == pytest.approx(60.0)  # no estimate: equal weights
    with pytest.raises(ValueError, match="one fraction"):
        eta_seconds([1.0], [0.0, 1.0], [0.0], 1.0)


@pytest.mark.parametrize("s, text", [(None, "?"), (4.4, "4s"), (185, "3m05s"), (3600 * 2 + 14 * 60 + 59, "2h14m")])
def test_format_duration(s: float | None, text: str) -> None:
    assert format_duration(s) == text


def test_status_line_leads_with_eta_then_counts_then_speed() -> None:
    line = status_line(6, 16, 2, 1, ["TD3-HER s=0.5 K=2"], 1234.0, 185.0, 250.0)
    assert line == ("ETA 4m10s | 6/16 runs done | 1.2k steps/s | 2 skipped | 1 job(s) failed | "
                    "running TD3-HER s=0.5 K=2 | 3m05s elapsed")
    assert status_line(0, 4, 0, 0, [], None, 3.0, None) == "ETA ? | 0/4 runs done | 3s elapsed"
    assert status_line(0, 4, 0, 0, [], None, 3.0, 400.0, estimated=True).startswith("ETA ~6m40s | ")


def test_fit_line_cuts_the_rest_never_the_eta() -> None:
    running = [f"TD3-HER s={s} K=4" for s in (0.5, 1.0)] * 4
    line = "[armrepro] " + status_line(12, 32, 0, 0, running, 5300.0, 3600.0 * 1.5, 7300.0)
    fitted = fit_line(line, 99)
    assert len(line) > 99 and len(fitted) == 99 and fitted.endswith("…")
    assert fitted.startswith("[armrepro] ETA 2h01m | 12/32 runs done | 5.3k steps/s | ")
    assert fit_line("[armrepro] ETA 2h01m | 12/32 runs done", 15) == "[armrepro] ETA 2h01m…"  # the ETA stays whole
    assert fit_line("short", 99) == "short"


def test_the_prior_estimate_counts_work_over_workers() -> None:
    assert estimate_seconds([], "batched") == 0.0 == estimate_seconds([0.0, 0.0], "batched", 2)
    one = estimate_seconds([100e9], "batched")
    assert one == pytest.approx(30.0 + 10.0)
    assert estimate_seconds([100e9] * 4, "batched", 2) == pytest.approx(2 * one)
    assert estimate_seconds([100e9, 1e9], "batched", 4) == pytest.approx(one)  # never below the largest job
    assert estimate_seconds([65e9], "sb3") == pytest.approx(10.0 + 10.0)  # one run of one seed


# --- the sweep's jobs ---------------------------------------------------------------------------
def _multirun_cfg(overrides: list[str]):
    with initialize_config_module("armrepro.conf", version_base="1.3"):
        return GlobalHydra.instance().hydra.compose_config("config", overrides, run_mode=RunMode.MULTIRUN)


def test_sweep_job_overrides_expand_the_grid_and_the_command_line() -> None:
    jobs = sweep_job_overrides(_multirun_cfg(["profile=smoke"]))
    assert jobs is not None and len(jobs) == 2 * 2 * 2 * 2  # smoke: n_seeds 2
    # the queue's order (longest first); the profile's strength axis comes after the grid's, so it varies fastest
    assert jobs[0][:4] == ["algo=td3", 'her="false"', "seed=0", "strength=0.5"]
    assert jobs[1][:4] == ["algo=td3", 'her="false"', "seed=0", "strength=1.0"]
    jobs = sweep_job_overrides(_multirun_cfg(["profile=smoke", "seed=0,1,2", "algo=ddpg"]))
    assert jobs is not None and len(jobs) == 1 * 2 * 2 * 3
    assert all("algo=ddpg" in j for j in jobs)


def test_plan_counts_runs_honestly_for_the_batched_backend(tmp_path: Path) -> None:
    base = ["profile=smoke", "backend=batched", f"out_root={tmp_path}", "algo=td3", "her=true"]
    jobs = [[*base, f"strength={s}", f"seed={k}"] for s in (0.5, 1.0) for k in (0, 1)]
    plans = plan_jobs(jobs)
    # seed 0 trains both seeds of its condition; the seed 1 jobs train nothing
    assert [len(p.run_dirs) for p in plans] == [2, 0, 2, 0]
    assert plans[1].cost == 0.0 and plans[0].cost > 0
    assert plans[0].label == "TD3-HER s=0.5 K=2"
    assert plans[0].run_dirs[1] == tmp_path / "batched/algo=td3/her=True/strength=0.5/seed=1"
    assert not any(plans[0].skipped)
    # a run finished earlier by this code is counted as skipped
    cfg = compose_config([*base, "strength=1.0", "seed=1"])
    rd = plans[2].run_dirs[1]
    rd.mkdir(parents=True)
    (rd / layout.DONE_FILE).write_text(json.dumps({"config_hash": config_hash(cfg),
                                                   "code_fingerprint": code_fingerprint()["id"]}))
    assert plan_jobs(jobs)[2].skipped == [False, True]


def test_plan_uses_the_sb3_backend_one_run_per_job(tmp_path: Path) -> None:
    plans = plan_jobs([["profile=smoke", "backend=sb3", f"out_root={tmp_path}", "algo=ddpg", 'her="false"', "seed=3"]])
    assert plans[0].label == "DDPG s=1 seed=3" and len(plans[0].run_dirs) == 1
    assert plans[0].run_dirs[0].name == "seed=3"


# --- the run-tree poll --------------------------------------------------------------------------
def _write_curve(rd: Path, steps: list[int]) -> None:
    rd.mkdir(parents=True, exist_ok=True)
    rows = "\n".join(f"{s},0.0,0.5" for s in steps)
    (rd / layout.CURVE_FILE).write_text(f"step,sim_minutes,fraction_success\n{rows}\n")


def test_curve_step_reads_the_last_evaluation(tmp_path: Path) -> None:
    assert curve_step(tmp_path) == 0  # no curve yet
    _write_curve(tmp_path, [0, 200])
    assert curve_step(tmp_path) == 200


def test_snapshot_counts_done_running_failed_and_skipped(tmp_path: Path) -> None:
    dirs = [tmp_path / f"r{i}" for i in range(4)]
    plans = [JobPlan(0, "A", [dirs[0]], ["h0"], 400, 2.0, [False], [0]),   # finished in the sweep
             JobPlan(1, "B", [dirs[1]], ["h1"], 400, 1.0, [False], [0]),   # running, half done
             JobPlan(2, "C", [dirs[2]], ["h2"], 400, 1.0, [False], [0]),   # failed
             JobPlan(3, "D", [dirs[3]], ["h3"], 400, 1.0, [True], [0]),    # finished before the sweep
             JobPlan(4, "E (in seed 0's batch)", [], [], 400, 0.0, [], [])]  # batched seed > 0: no runs
    dirs[0].mkdir()
    (dirs[0] / layout.DONE_FILE).write_text(json.dumps({"config_hash": "h0",
                                                        "code_fingerprint": code_fingerprint()["id"]}))
    _write_curve(dirs[1], [0, 200])
    markers = tmp_path / "markers"
    markers.mkdir()
    for n in (0, 1, 2, 4):
        (markers / f"job_{n}.start").write_text("1")
    for n, status in ((0, "COMPLETED"), (2, "FAILED"), (4, "COMPLETED")):
        (markers / f"job_{n}.end").write_text(status)
    cb = SweepProgress()
    cb.markers = str(markers)
    cb._parent_state = {"plans": plans, "t0": 0.0, "done_reported": set(), "n_parallel": 1}
    snap = cb.snapshot()
    assert snap is not None
    assert (snap.runs_done, snap.runs_total, snap.skipped, snap.failed_jobs, snap.failed_runs) == (2, 4, 1, 1, 1)
    assert snap.running == ["B"] and snap.steps_gained == 400 + 200
    assert sorted(snap.finished_labels) == ["A", "C FAILED"]
    assert snap.eta_s is not None and snap.eta_s > 0
    assert cb.snapshot().finished_labels == []  # each ended job is reported once


def test_callback_pickles_without_its_thread_for_the_job_processes(tmp_path: Path) -> None:
    cb = SweepProgress(interval_s=0.5)
    cb.markers, cb.live = str(tmp_path), True
    cb._parent_state = {"stop": __import__("threading").Event()}
    clone = pickle.loads(pickle.dumps(cb))
    assert clone.markers == str(tmp_path) and clone.live and clone._parent_state is None


def test_job_markers_written_by_the_job_process(tmp_path: Path) -> None:
    from omegaconf import OmegaConf

    cb = SweepProgress()
    cfg = OmegaConf.create({"hydra": {"job": {"num": 7}}})
    cb.on_job_start(cfg)  # no marker directory (a single run): nothing happens
    assert not any(tmp_path.iterdir())
    cb.markers = str(tmp_path)
    cb.on_job_start(cfg)
    cb.on_job_end(cfg, job_return=type("R", (), {"status": type("S", (), {"name": "FAILED"})()})())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job_7.end", "job_7.start"]
    assert (tmp_path / "job_7.end").read_text() == "FAILED"


def test_job_lines_clear_the_live_line_first() -> None:
    buf = io.StringIO()
    s = _ClearLineStream(buf)
    s.write("[armrepro] one")
    s.write(" line\n[armrepro] two\n")
    assert buf.getvalue() == "\r\x1b[K[armrepro] one line\n\r\x1b[K[armrepro] two\n"


@pytest.mark.slow
def test_a_sweep_prints_progress_and_a_summary_and_leaves_no_markers(tmp_path: Path) -> None:
    """One batched smoke condition (2 jobs, ~30 s): plain progress lines off a TTY, the summary, no leftovers."""
    cmd = [sys.executable, "-m", "armrepro", "-m", "profile=smoke", "backend=batched", f"out_root={tmp_path}",
           "algo=ddpg", "her=false", "strength=1.0"]
    p = subprocess.run(cmd, check=False, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "[armrepro] sweep: profile smoke, backend batched, 2 runs in 2 jobs (0 finished earlier), estimate ~" \
        in p.stderr
    assert "run done: DDPG s=1 seed=0 (" in p.stderr and "run done: DDPG s=1 seed=1 (" in p.stderr
    assert "#0 : " not in p.stderr and "#0 : " in (tmp_path / "multirun.log").read_text()
    assert "sweep finished: 2/2 runs done (2 trained, 0 finished earlier), none failed" in p.stderr
    assert "\r" not in p.stderr  # not a terminal: no in-place redraws
    assert not list(tmp_path.glob(".progress-*"))


def test_summary_counts_failures_and_removes_the_markers(tmp_path: Path) -> None:
    import threading
    import time

    markers = tmp_path / "markers"
    markers.mkdir()
    (markers / "job_0.start").write_text("1")
    (markers / "job_0.end").write_text("FAILED")
    buf = io.StringIO()
    thread = threading.Thread(target=lambda: None)
    thread.start()
    cb = SweepProgress()
    cb.markers = str(markers)
    cb._parent_state = {"plans": [JobPlan(0, "A", [tmp_path / "r0", tmp_path / "r1"], ["h0", "h1"], 400, 1.0,
                                          [False, True], [0, 0])],
                        "t0": time.perf_counter(), "stop": threading.Event(), "stream": buf, "done_reported": set(),
                        "n_parallel": 1, "closed": False, "thread": thread}
    cb._close("stopped")
    cb._close("stopped")  # once only (on_multirun_end, then atexit)
    assert buf.getvalue() == ("[armrepro] stopped: 1 of 2 runs done, resume with the same command (finished runs "
                              "are skipped, the others resume from their last checkpoint), 1 run failed (1 job: see "
                              "the errors above), wall time 0s\n")
    assert not markers.exists()


# --- the line on a terminal, off a terminal, and at Ctrl-C ------------------------------------------
def _state(plans: list[JobPlan], buf: io.StringIO, **more) -> dict:
    import threading
    import time

    return {"plans": plans, "t0": time.perf_counter() - 90.0, "stop": threading.Event(), "stream": buf,
            "done_reported": set(), "runs_reported": set(), "n_parallel": 2, "closed": False, "prior": 600.0,
            "last_eta_line": time.perf_counter(), **more}


def test_a_terminal_of_100_columns_shows_the_eta(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    monkeypatch.setattr("shutil.get_terminal_size", lambda fallback=(80, 24): os.terminal_size((100, 24)))
    plans = [JobPlan(n, f"TD3-HER s={n} K=32 with a long label", [tmp_path / f"r{n}"], [f"h{n}"], 400, 1.0,
                     [False], [0]) for n in range(4)]
    markers = tmp_path / "markers"
    markers.mkdir()
    for n in range(4):
        (markers / f"job_{n}.start").write_text("1")
    buf = io.StringIO()
    cb = SweepProgress()
    cb.markers, cb.live = str(markers), True
    cb._parent_state = _state(plans, buf)
    cb.poll_once()
    drawn = buf.getvalue()
    assert drawn.startswith("\r\x1b[K[armrepro] ETA ~")  # nothing measured yet: the prior estimate, counted down
    assert len(drawn.removeprefix("\r\x1b[K")) == 99 and drawn.endswith("…")
    assert "ETA ~8m30s | 0/4 runs done" in drawn


def test_off_a_terminal_one_line_per_finished_run_and_a_periodic_eta(tmp_path: Path) -> None:
    rds = [tmp_path / "seed=0", tmp_path / "seed=1"]
    plans = [JobPlan(0, "DDPG s=1 K=2", rds, ["h0", "h1"], 400, 1.0, [False, False], [0, 0], condition="DDPG s=1")]
    markers = tmp_path / "markers"
    markers.mkdir()
    (markers / "job_0.start").write_text("1")
    rds[0].mkdir()
    (rds[0] / layout.DONE_FILE).write_text(json.dumps({"config_hash": "h0",
                                                       "code_fingerprint": code_fingerprint()["id"]}))
    buf = io.StringIO()
    cb = SweepProgress(eta_every_s=0.0)
    cb.markers = str(markers)
    cb._parent_state = _state(plans, buf)
    cb.poll_once()
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("[armrepro] run done: DDPG s=1 seed=0 (1/2 runs done, ETA ")
    assert lines[1].startswith("[armrepro] ETA ") and "1/2 runs done" in lines[1] and len(lines) == 2
    cb.eta_every_s = 3600.0
    cb.poll_once()  # nothing new finished, no ETA line due
    assert len(buf.getvalue().splitlines()) == 2


def test_hydra_job_listing_goes_to_the_log_not_the_console(tmp_path: Path) -> None:
    import logging

    from armrepro.runs.progress import _JobListToLog

    console = io.StringIO()
    handler = logging.StreamHandler(console)
    handler.addFilter(_JobListToLog(tmp_path / "multirun.log"))
    log = logging.getLogger("test.joblist")
    log.addHandler(handler)
    log.propagate = False
    log.warning("Launching 2 jobs")
    log.warning("\t#0 : algo=td3 seed=0")
    log.warning("\t#1 : algo=td3 seed=1")
    assert console.getvalue() == "Launching 2 jobs\n"
    assert (tmp_path / "multirun.log").read_text() == "#0 : algo=td3 seed=0\n#1 : algo=td3 seed=1\n"


def _sweep(tmp_path: Path, *more: str) -> list[str]:
    return [sys.executable, "-m", "armrepro", "-m", "profile=smoke", "backend=batched", f"out_root={tmp_path}",
            "algo=td3", "her=true", "strength=1.0", "seed=0", "hydra.launcher.n_jobs=1", *more]


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_in_a_pseudo_terminal_of_100_columns_every_redraw_fits_and_shows_the_eta(tmp_path: Path) -> None:
    import fcntl
    import os
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    p = subprocess.Popen(_sweep(tmp_path, "profile.total_timesteps=1200"), cwd=tmp_path, stdout=slave,
                         stderr=slave, stdin=subprocess.DEVNULL, env=env)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        out += chunk
    assert p.wait(timeout=60) == 0, out.decode()[-3000:]
    text = out.decode()
    redraws = [seg.split("\r\n")[0].removeprefix("\x1b[K") for seg in text.split("\r")
               if seg.startswith("\x1b[K[armrepro] ETA ")]
    assert redraws, text[-3000:]
    assert all(len(r) <= 99 and r.startswith("[armrepro] ETA ") for r in redraws), redraws
    assert "#0 : " not in text


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_ctrl_c_says_stopped_leaves_no_markers_and_the_rerun_resumes(tmp_path: Path) -> None:
    import os
    import signal
    import time

    cmd = _sweep(tmp_path, "profile.total_timesteps=4000")
    p = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    ckpt = tmp_path / "batched/profile.total_timesteps=4000/algo=td3/her=True/strength=1.0/seed=1"
    deadline = time.monotonic() + 240
    while not list(ckpt.glob(f"{layout.CHECKPOINT_DIR}/step_*/COMPLETE")):
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()[1][-3000:]
        time.sleep(0.5)
    os.killpg(p.pid, signal.SIGINT)  # Ctrl-C: the whole foreground group
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 130, err[-3000:]
    assert "[armrepro] stopped: 0 of 2 runs done, resume with the same command" in err
    time.sleep(2)  # a job process that ended after the parent must not bring the markers back
    assert not list(tmp_path.glob(".progress-*"))
    again = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "[armrepro] resuming td3 her=true strength=1.0 seeds 0, 1 from step " in again.stderr
