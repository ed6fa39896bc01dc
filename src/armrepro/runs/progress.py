"""Live progress of a sweep (``python -m armrepro -m``): runs done of total, what runs, speed and ETA.

:class:`SweepProgress` is a Hydra callback (``hydra.callbacks.progress`` in ``conf/config.yaml``).
In the parent process of a sweep it expands the sweep into its jobs and their run directories
(:func:`sweep_job_overrides`, :func:`plan_jobs`), then a daemon thread polls the run tree and
shows one line on stderr: redrawn in place when stderr is a terminal, one plain line per finished
job otherwise. Each job's process marks its start and end in a small directory next to the runs
(``<sweep dir>/.progress-<pid>``, removed when the sweep ends), so the parent knows what runs and
what failed whatever the launcher (joblib, submitit).

What the parent reads, never writes: each run's ``done.json`` (finished) and the last row of its
``learning_curve.csv`` (env steps reached at the last evaluation). Nothing here is part of a
run's identity, and no stage reads the markers.

A job that skips runs another process holds (:mod:`armrepro.runs.locked`) lists them in
``job_<n>.elsewhere``; the summary counts them as "running elsewhere", and the command exits with
status 3 when any is still unfinished at the sweep's end (:func:`unfinished_elsewhere`).

The numbers are plain functions (:func:`eta_seconds`, :func:`format_duration`,
:func:`status_line`): the ETA is the cost-weighted work left (``armrepro.runs.schedule.job_cost``)
divided by the cost-weighted rate measured so far in this sweep.
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from armrepro.runs import layout

BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
PATH_LEVEL_KEYS = ("seed", "strength")  # plain values that change only a run's directory, not its variant


# --- pure numbers -------------------------------------------------------------------------------
def eta_seconds(costs: Sequence[float], fractions: Sequence[float], fractions0: Sequence[float],
                elapsed_s: float, n_parallel: int = 1) -> float | None:
    """Seconds left for jobs of estimated ``costs`` now ``fractions`` done (``fractions0`` at the start).

    The rate is the cost-weighted progress made in ``elapsed_s`` seconds; the largest job left runs
    on one of the ``n_parallel`` workers at most, so the ETA is never below its time alone.
    None before any progress was measured; 0 when nothing is left.
    """
    if not (len(costs) == len(fractions) == len(fractions0)):
        raise ValueError("eta_seconds: need one fraction and one start fraction per cost")
    w = list(costs) if sum(costs) > 0 else [1.0] * len(costs)  # no estimate: every job costs the same
    left = [c * max(0.0, 1.0 - f) for c, f in zip(w, fractions)]
    remaining = sum(left)
    if remaining <= 0:
        return 0.0
    gained = sum(c * max(0.0, f - f0) for c, f, f0 in zip(w, fractions, fractions0))
    if elapsed_s <= 0 or gained <= 0:
        return None
    rate = gained / elapsed_s
    return max(remaining / rate, max(left) * max(1, n_parallel) / rate)


def format_duration(seconds: float | None) -> str:
    """``45s``, ``3m05s``, ``2h14m``; ``?`` for None."""
    if seconds is None:
        return "?"
    s = round(max(0.0, seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def format_rate(steps_per_s: float) -> str:
    """Env steps per second, e.g. ``830 steps/s`` or ``12.4k steps/s``."""
    return f"{steps_per_s / 1000:.1f}k steps/s" if steps_per_s >= 1000 else f"{steps_per_s:.0f} steps/s"


def status_line(runs_done: int, runs_total: int, skipped: int, failed: int, running: Sequence[str],
                steps_per_s: float | None, elapsed_s: float, eta_s: float | None, elsewhere: int = 0) -> str:
    """The one progress line: runs done of total, failures, runs held by other processes, what runs, speed, ETA."""
    parts = [f"sweep: {runs_done}/{runs_total} runs done" + (f" ({skipped} skipped)" if skipped else "")]
    if failed:
        parts[0] += f", {failed} job(s) failed"
    if elsewhere:
        parts[0] += f", {elsewhere} running elsewhere"
    if running:
        parts.append("running " + ", ".join(running))
    if steps_per_s is not None:
        parts.append(format_rate(steps_per_s))
    parts.append(f"{format_duration(elapsed_s)} elapsed, ETA {format_duration(eta_s)}")
    return " | ".join(parts)


def submitit_log_hint(folder: str) -> str:
    """Where a submitit launcher's jobs write their stdout / stderr (``folder`` = ``hydra.launcher.submitit_folder``)."""
    where = str(Path(folder.replace("%j", "JOBID")).resolve()).replace("JOBID", "<job id>")
    return f"submitit: each job's output is in {where}/<job id>_<task>_log.out and _log.err"


# --- the sweep's jobs ---------------------------------------------------------------------------
def sweep_job_overrides(cfg: DictConfig) -> list[list[str]] | None:
    """The override list of every job Hydra's basic sweeper launches for ``cfg``, in order (None for another sweeper)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    if OmegaConf.select(cfg, "hydra.sweeper._target_") != BASIC_SWEEPER:
        return None
    params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True) if cfg.hydra.sweeper.params else {}
    args = [f"{k}={v}" for k, v in (params or {}).items()]
    args += [str(o) for o in OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False)]  # type: ignore[union-attr]
    overrides = OverridesParser.create().parse_overrides(args)
    return [job for batch in BasicSweeper.split_arguments(overrides, None) for job in batch]


@dataclass
class JobPlan:
    """One sweep job: what it trains (run directories, env steps per run) and its estimated cost."""

    num: int
    label: str
    run_dirs: list[Path]
    run_hashes: list[str]
    total_steps: int
    cost: float
    skipped: list[bool] = field(default_factory=list)  # per run: finished before the sweep started
    steps0: list[int] = field(default_factory=list)  # per run: env steps reached before the sweep started


def _key_of(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def plan_jobs(job_overrides: Sequence[Sequence[str]]) -> list[JobPlan]:
    """The :class:`JobPlan` of every job (one config composed per group of jobs differing only in seed / strength)."""
    from dataclasses import replace

    from armrepro.algorithms import condition_label
    from armrepro.config import Backend, compose_config
    from armrepro.runs.driver import condition_configs, run_status
    from armrepro.runs.identity import config_hash, run_dir_of
    from armrepro.runs.schedule import job_cost

    composed: dict[tuple[str, ...], Any] = {}
    plans = []
    for num, job in enumerate(job_overrides):
        ovs = [o for o in job if not _key_of(o).startswith("hydra")]
        group = tuple(o for o in ovs if _key_of(o) not in PATH_LEVEL_KEYS)
        if group not in composed:
            composed[group] = compose_config(list(group))
        c = composed[group]
        values = {_key_of(o): o.split("=", 1)[1] for o in ovs if _key_of(o) in PATH_LEVEL_KEYS}
        c = replace(c, seed=int(values.get("seed", c.seed)), strength=float(values.get("strength", c.strength)))
        cond = f"{condition_label(str(c.algo.name), bool(c.her.enabled))} s={c.strength:g}"
        if c.backend == Backend.batched:
            cfgs = condition_configs(c) if c.seed == 0 else []
            label = f"{cond} K={len(cfgs)}" if cfgs else f"{cond} seed={c.seed} (in seed 0's batch)"
        else:
            cfgs, label = [c], f"{cond} seed={c.seed}"
        plan = JobPlan(num, label, [run_dir_of(x) for x in cfgs], [config_hash(x) for x in cfgs],
                       int(c.profile.total_timesteps), float(job_cost(c)))
        for x, rd in zip(cfgs, plan.run_dirs):
            status, _ = run_status(x, rd)
            plan.skipped.append(status == "finished" or (status == "stale" and bool(x.keep_stale)))
            plan.steps0.append(0 if status != "todo" else curve_step(rd))
        plans.append(plan)
    return plans


# --- what the run tree says ---------------------------------------------------------------------
def curve_step(run_dir: Path) -> int:
    """Env steps of the last row of the run's ``learning_curve.csv`` (0 when absent or unreadable)."""
    try:
        lines = (run_dir / layout.CURVE_FILE).read_text().strip().splitlines()
        col = lines[0].split(",").index("step")
        return int(float(lines[-1].split(",")[col])) if len(lines) > 1 else 0
    except (OSError, ValueError, IndexError):
        return 0


def run_finished(run_dir: Path, chash: str) -> bool:
    """True when the run's done.json is there and was written for config hash ``chash`` by this code."""
    from armrepro.runs.artifacts import read_done
    from armrepro.runs.identity import stale_reason

    done = read_done(run_dir)
    return done is not None and stale_reason(done, chash) is None


@dataclass
class Snapshot:
    """The sweep's state at one poll (counts of runs, the running jobs' labels, ETA inputs)."""

    runs_done: int
    runs_total: int
    skipped: int
    failed_jobs: int
    failed_runs: int
    running: list[str]
    steps_gained: int
    eta_s: float | None
    finished_labels: list[str]
    elsewhere: int = 0  # unfinished runs this sweep skipped because another process holds them
    by_other: int = 0  # runs this sweep skipped as held elsewhere that the other process has finished


class _ClearLineStream:
    """A job's stderr that clears the parent's progress line before each line it writes (TTY sweeps)."""

    def __init__(self, stream: TextIO) -> None:
        self._s = stream
        self._bol = True

    def write(self, text: str) -> int:
        out = []
        for piece in text.splitlines(keepends=True):
            out.append(("\r\x1b[K" if self._bol else "") + piece)
            self._bol = piece.endswith("\n")
        self._s.write("".join(out))
        return len(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._s, name)


# --- the callback -------------------------------------------------------------------------------
class SweepProgress(Callback):
    """Hydra callback: one live progress line on stderr for a sweep; nothing for a single run."""

    def __init__(self, interval_s: float = 1.0, plain_interval_s: float = 5.0) -> None:
        self.interval_s = float(interval_s)
        self.plain_interval_s = float(plain_interval_s)
        self.markers: str | None = None  # set in the parent; the jobs get it with the pickled callback
        self.live = False  # the parent redraws its line in place (stderr is a terminal)
        self.clear_job_lines = False  # the jobs' stderr is the parent's terminal: clear the line first
        self._parent_state: dict[str, Any] | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {"interval_s": self.interval_s, "plain_interval_s": self.plain_interval_s,
                "markers": self.markers, "live": self.live, "clear_job_lines": self.clear_job_lines,
                "_parent_state": None}

    # parent process ------------------------------------------------------------------------------
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Expand the sweep, make the marker directory and start the polling thread."""
        stream = sys.stderr
        t0 = time.perf_counter()
        try:
            jobs = sweep_job_overrides(config)
            plans = plan_jobs(jobs) if jobs is not None else None
        except Exception as e:  # noqa: BLE001 - progress must never stop a sweep
            from armrepro.config import ConfigError

            if not isinstance(e, ConfigError):  # a rejected config: the jobs say so themselves
                print(f"[armrepro] sweep progress unavailable ({type(e).__name__}: {e})", file=stream)
            plans = None
        markers = Path(str(config.hydra.sweep.dir)).resolve() / f".progress-{os.getpid()}"
        markers.mkdir(parents=True, exist_ok=True)
        self.markers = str(markers)
        self.live = bool(getattr(stream, "isatty", lambda: False)())
        launcher = str(OmegaConf.select(config, "hydra.launcher._target_", default=""))
        # only jobs that write to this terminal clear the live line (joblib's processes; not submitit's logs)
        self.clear_job_lines = self.live and "joblib" in launcher.lower()
        folder = OmegaConf.select(config, "hydra.launcher.submitit_folder", default=None)
        if folder is not None:
            print(f"[armrepro] {submitit_log_hint(str(folder))}", file=stream, flush=True)
        stop = threading.Event()
        state: dict[str, Any] = {"plans": plans, "t0": t0, "stop": stop, "stream": stream,
                                 "last": None, "done_reported": set(), "n_parallel": 1, "closed": False}
        self._parent_state = state
        if plans is not None:
            n_runs = sum(len(p.run_dirs) for p in plans)
            n_skip = sum(sum(p.skipped) for p in plans)
            print(f"[armrepro] sweep: {_n(len(plans), 'job')}, {_n(n_runs, 'run')} ({n_skip} finished earlier)", file=stream,
                  flush=True)
        thread = threading.Thread(target=self._poll_loop, name="sweep-progress", daemon=True)
        state["thread"] = thread
        thread.start()
        atexit.register(self._close, "stopped")

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Stop the thread and print the summary (runs trained, skipped, failed; wall time)."""
        self._close("finished")

    def snapshot(self) -> Snapshot | None:
        """Poll the run tree and the markers once (parent only)."""
        st = self._parent_state
        if st is None or st["plans"] is None:
            return None
        plans: list[JobPlan] = st["plans"]
        markers = Path(self.markers) if self.markers else None
        started = {int(mp.stem.split("_")[1]) for mp in markers.glob("job_*.start")} if markers else set()
        ended = {}
        if markers:
            for mp in markers.glob("job_*.end"):
                try:
                    ended[int(mp.stem.split("_")[1])] = mp.read_text().strip()
                except (OSError, ValueError):
                    continue
        held = {d["run_dir"] for d in elsewhere_in(markers)} if markers else set()
        costs, fr, fr0, running, finished_labels = [], [], [], [], []
        done = total = skipped = failed_runs = gained = elsewhere = by_other = 0
        for p in plans:
            job_fr, job_fr0, job_cost, pending_runs = [], [], 0.0, 0
            cost_per_run = p.cost / max(1, len(p.run_dirs))
            for rd, h, sk, s0 in zip(p.run_dirs, p.run_hashes, p.skipped, p.steps0):
                total += 1
                if sk:
                    done += 1
                    skipped += 1
                    continue
                if held and str(rd.resolve()) in held:  # another process trains it: neither this sweep's work nor a failure
                    if run_finished(rd, h):
                        done += 1
                        by_other += 1
                    else:
                        elsewhere += 1
                    continue
                pending_runs += 1
                job_cost += cost_per_run
                if run_finished(rd, h):
                    done += 1
                    f = 1.0
                    gained += p.total_steps - s0
                else:
                    step = curve_step(rd) if p.num in started else s0
                    f = min(1.0, step / p.total_steps) if p.total_steps else 0.0
                    gained += max(0, step - s0)
                    if ended.get(p.num, "COMPLETED") != "COMPLETED":
                        failed_runs += 1
                job_fr.append(f)
                job_fr0.append(s0 / p.total_steps if p.total_steps else 0.0)
            failed = ended.get(p.num, "COMPLETED") != "COMPLETED"
            if pending_runs and not failed:  # a failed job has nothing left to do: out of the ETA
                costs.append(job_cost)
                fr.append(sum(job_fr) / len(job_fr))
                fr0.append(sum(job_fr0) / len(job_fr0))
            if pending_runs:
                if p.num in started and p.num not in ended:
                    running.append(p.label)
                if p.num in ended and p.num not in st["done_reported"]:
                    st["done_reported"].add(p.num)
                    finished_labels.append(p.label + ("" if ended[p.num] == "COMPLETED" else " FAILED"))
        st["n_parallel"] = max(st["n_parallel"], len(running))
        elapsed = time.perf_counter() - st["t0"]
        failed_jobs = sum(1 for s in ended.values() if s != "COMPLETED")
        eta = eta_seconds(costs, fr, fr0, elapsed, st["n_parallel"]) if costs else 0.0
        return Snapshot(done, total, skipped, failed_jobs, failed_runs, running, gained, eta, finished_labels,
                        elsewhere, by_other)

    def _line(self, snap: Snapshot) -> str:
        st = self._parent_state
        assert st is not None
        elapsed = time.perf_counter() - st["t0"]
        rate = snap.steps_gained / elapsed if elapsed > 0 and snap.steps_gained > 0 else None
        return status_line(snap.runs_done, snap.runs_total, snap.skipped, snap.failed_jobs, snap.running,
                           rate, elapsed, snap.eta_s, snap.elsewhere)

    def _poll_loop(self) -> None:
        st = self._parent_state
        assert st is not None
        stream, stop = st["stream"], st["stop"]
        interval = self.interval_s if self.live else self.plain_interval_s
        while not stop.wait(interval):
            try:
                snap = self.snapshot()
                if snap is None:
                    continue
                line = self._line(snap)
                if self.live:
                    width = shutil.get_terminal_size((120, 24)).columns - 1
                    stream.write("\r\x1b[K[armrepro] " + line[: max(20, width - 11)])
                    stream.flush()
                elif snap.finished_labels:
                    stream.write(f"[armrepro] {line} (ended: {', '.join(snap.finished_labels)})\n")
                    stream.flush()
            except Exception:  # noqa: BLE001, S112 - a failed poll is retried, never fatal
                continue

    def _close(self, how: str) -> None:
        st = self._parent_state
        if st is None or st["closed"]:
            return
        st["closed"] = True
        st["stop"].set()
        st["thread"].join(timeout=5)
        stream = st["stream"]
        elapsed = time.perf_counter() - st["t0"]
        snap = None
        try:
            snap = self.snapshot()
        except Exception:  # noqa: BLE001
            snap = None
        if self.live:
            stream.write("\r\x1b[K")
        if self.markers:  # the runs other processes held, for the command's exit status (unfinished_elsewhere)
            _elsewhere.extend(elsewhere_in(Path(self.markers)))
        if snap is not None:
            trained = snap.runs_done - snap.skipped - snap.by_other
            failed = (f"{_n(snap.failed_runs, 'run')} failed ({_n(snap.failed_jobs, 'job')}: see the errors above)"
                      if snap.failed_jobs else "none failed")
            other = f", {snap.by_other} trained by another process" if snap.by_other else ""
            held = f", {snap.elsewhere} running elsewhere" if snap.elsewhere else ""
            msg = (f"sweep {how}: {snap.runs_done}/{snap.runs_total} runs done ({trained} trained, "
                   f"{snap.skipped} finished earlier{other}){held}, {failed}, wall time {format_duration(elapsed)}")
        else:
            msg = f"sweep {how}, wall time {format_duration(elapsed)}"
        stream.write(f"[armrepro] {msg}\n")
        stream.flush()
        if self.markers:
            shutil.rmtree(self.markers, ignore_errors=True)

    # job processes -------------------------------------------------------------------------------
    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        """In a sweep's job: mark the job started (and keep its stderr lines off the parent's live line)."""
        if self.markers is None:
            return
        num = OmegaConf.select(config, "hydra.job.num")
        if num is None:
            return
        _touch(Path(self.markers) / f"job_{int(num)}.start", str(os.getpid()))
        _set_job((Path(self.markers), int(num)))  # where note_elsewhere writes this job's runs held elsewhere
        if self.clear_job_lines and not isinstance(sys.stderr, _ClearLineStream):
            sys.stderr = _ClearLineStream(sys.stderr)  # type: ignore[assignment]

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        """In a sweep's job: mark the job ended with its status (COMPLETED / FAILED)."""
        if self.markers is None:
            return
        num = OmegaConf.select(config, "hydra.job.num")
        if num is None:
            return
        status = getattr(getattr(job_return, "status", None), "name", "COMPLETED")
        _touch(Path(self.markers) / f"job_{int(num)}.end", str(status))
        _set_job(None)


# --- runs held by other processes (armrepro.runs.locked) -----------------------------------------
_job: tuple[Path, int] | None = None  # this process's sweep job: (marker directory, job number)
_elsewhere: list[dict[str, Any]] = []  # runs skipped as held elsewhere: a single run's, or a sweep's at its end


def note_elsewhere(runs: Sequence[Any]) -> None:
    """Record the runs (``locked.Elsewhere``) this process skipped because another process holds them.

    In a sweep's job they go to the job's marker (``job_<n>.elsewhere``) for the parent's summary;
    in a single run, to this process's list (:func:`unfinished_elsewhere`).
    """
    items = [r.as_dict() for r in runs]
    if not items:
        return
    if _job is None:
        _elsewhere.extend(items)
        return
    markers, num = _job
    path = markers / f"job_{num}.elsewhere"
    _touch(path, json.dumps(_read_list(path) + items))


def elsewhere_in(markers: Path) -> list[dict[str, Any]]:
    """Every run the jobs of a sweep (marker directory ``markers``) found held by another process."""
    return [d for p in sorted(markers.glob("job_*.elsewhere")) for d in _read_list(p)]


def unfinished_elsewhere() -> list[dict[str, Any]]:
    """The runs this command skipped as held by another process that are still unfinished (once each)."""
    seen: dict[str, dict[str, Any]] = {}
    for d in _elsewhere:
        if d["run_dir"] not in seen and not run_finished(Path(d["run_dir"]), d["config_hash"]):
            seen[d["run_dir"]] = d
    return list(seen.values())


def reset_elsewhere() -> None:
    """Forget the runs recorded as held elsewhere (a new command in this process)."""
    _set_job(None)
    _elsewhere.clear()


def _set_job(job: tuple[Path, int] | None) -> None:
    global _job
    _job = job


def _read_list(path: Path) -> list[dict[str, Any]]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return []
    return [d for d in data if isinstance(d, dict) and "run_dir" in d and "config_hash" in d] \
        if isinstance(data, list) else []


def _n(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _touch(path: Path, text: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError:
        pass  # a missing marker only makes the progress line less precise


__all__ = [
    "JobPlan",
    "Snapshot",
    "SweepProgress",
    "curve_step",
    "elsewhere_in",
    "eta_seconds",
    "format_duration",
    "format_rate",
    "note_elsewhere",
    "plan_jobs",
    "run_finished",
    "status_line",
    "submitit_log_hint",
    "sweep_job_overrides",
    "unfinished_elsewhere",
]
