"""Live progress of a sweep (``python -m armrepro -m``): runs done of total, what runs, speed and ETA.

:class:`SweepProgress` is a Hydra callback (``hydra.callbacks.progress`` in ``conf/config.yaml``).
In the parent process of a sweep it expands the sweep into its jobs and their run directories
(:func:`sweep_job_overrides`, :func:`plan_jobs`), then a daemon thread polls the run tree and
shows one line on stderr: redrawn in place when stderr is a terminal and cut to its width (ETA
first, never cut: :func:`fit_line`); otherwise one plain line per finished run and the whole line
every ``eta_every_s``. Before anything is measured the ETA is a prior estimate
(:func:`estimate_seconds`, shown ``~``), which the sweep's header also names with its profile,
backend and number of runs. Hydra's per-job listing goes to ``multirun.log`` in the sweep
directory, not the console. Ctrl-C prints ``stopped: N of M runs done, resume with the same
command`` and removes the markers. Each job's process marks its start and end in a small directory next to the runs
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
import logging
import os
import re
import shutil
import signal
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
from armrepro.study.sweep import split_jobs

BASIC_SWEEPER = "BasicSweeper"  # the class name of Hydra's basic sweeper (``hydra.sweeper._target_``)
PREFIX = "[armrepro] "
#: Hydra's per-job listing of a sweep (``#24 : algo=td3 ...``), beside multirun.yaml in the sweep directory
JOB_LIST_LOG = "multirun.log"
#: The loggers that list a sweep's jobs besides the configured launcher's own module (Hydra's basic
#: launcher logs from the module of ``hydra.launcher._target_``): the joblib and submitit plugins'
LAUNCHER_LOGGERS = ("hydra_plugins.hydra_joblib_launcher._core", "hydra_plugins.hydra_submitit_launcher.submitit_launcher")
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
                steps_per_s: float | None, elapsed_s: float, eta_s: float | None, elsewhere: int = 0,
                estimated: bool = False) -> str:
    """The one progress line: ETA first, then runs done of total, speed, and the rest (failures, what runs).

    ``estimated``: the ETA is the prior estimate (nothing measured yet), shown as ``~``.
    """
    parts = [f"ETA {'~' if estimated and eta_s is not None else ''}{format_duration(eta_s)}",
             f"{runs_done}/{runs_total} runs done"]
    if steps_per_s is not None:
        parts.append(format_rate(steps_per_s))
    rest = [f"{skipped} skipped"] if skipped else []
    if failed:
        rest.append(f"{failed} job(s) failed")
    if elsewhere:
        rest.append(f"{elsewhere} running elsewhere")
    if running:
        rest.append("running " + ", ".join(running))
    rest.append(f"{format_duration(elapsed_s)} elapsed")
    return " | ".join(parts + rest)


def fit_line(line: str, width: int) -> str:
    """``line`` cut to ``width`` characters with a trailing ``…``; the first field (the ETA) is never cut."""
    if len(line) <= width:
        return line
    head = line.split(" | ", 1)[0]
    return line[: max(len(head), width - 1)] + "…"


#: The prior cost model of a job, before anything is measured: (matmul FLOP per second of one core,
#: fixed seconds per job for start and evaluations), fitted to docs/timing.md's timings on 2-core
#: machines (quick TD3 condition 2.2 min, paper TD3 58 min / DDPG 35 min batched; sb3 paper runs 2.5-3.9 min).
PRIOR_COST_MODEL: dict[str, tuple[float, float]] = {"batched": (10e9, 30.0), "sb3": (6.5e9, 10.0)}


def estimate_seconds(job_costs: Sequence[float], backend: str, n_workers: int = 1) -> float:
    """Prior wall seconds of jobs of estimated matmul ``job_costs`` on ``n_workers`` cores (0: nothing to do)."""
    rate, fixed = PRIOR_COST_MODEL.get(backend, PRIOR_COST_MODEL["sb3"])
    times = [fixed + c / rate for c in job_costs if c > 0]
    if not times:
        return 0.0
    return max(sum(times) / max(1, n_workers), max(times))


def submitit_log_hint(folder: str) -> str:
    """Where a submitit launcher's jobs write their stdout / stderr (``folder`` = ``hydra.launcher.submitit_folder``)."""
    where = str(Path(folder.replace("%j", "JOBID")).resolve()).replace("JOBID", "<job id>")
    return f"submitit: each job's output is in {where}/<job id>_<task>_log.out and _log.err"


# --- the sweep's jobs ---------------------------------------------------------------------------
def sweep_job_overrides(cfg: DictConfig) -> list[list[str]] | None:
    """The override list of every job Hydra's basic sweeper launches for ``cfg``, in order (None for another sweeper)."""
    if str(OmegaConf.select(cfg, "hydra.sweeper._target_", default="")).rsplit(".", 1)[-1] != BASIC_SWEEPER:
        return None
    params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True) if cfg.hydra.sweeper.params else {}
    args = [f"{k}={v}" for k, v in (params or {}).items()]
    args += [str(o) for o in OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False)]  # type: ignore[union-attr]
    return split_jobs(args)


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
    condition: str = ""  # e.g. ``TD3-HER s=0.5``: with each run's seed, the run's label

    def pending_cost(self) -> float:
        """The estimated cost of the runs not finished before the sweep."""
        n = len(self.run_dirs)
        return self.cost * (n - sum(self.skipped)) / n if n else 0.0

    def run_label(self, run_dir: Path) -> str:
        """``TD3-HER s=0.5 seed=1``: one run of this job."""
        return f"{self.condition or self.label} {run_dir.name}"


def _key_of(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def plan_jobs(job_overrides: Sequence[Sequence[str]], multirun: bool = True) -> list[JobPlan]:
    """The :class:`JobPlan` of every job (one config composed per group of jobs differing only in seed / strength).

    Each job trains what :func:`armrepro.runs.jobs.configs_to_train` says (``multirun``: the jobs of a ``-m`` sweep).
    """
    from dataclasses import replace

    from armrepro.algorithms import condition_label
    from armrepro.config import Backend, compose_config
    from armrepro.runs.driver import run_status
    from armrepro.runs.identity import config_hash, run_dir_of
    from armrepro.runs.jobs import configs_to_train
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
        cfgs = configs_to_train(c, multirun)
        if c.backend == Backend.batched and multirun:
            label = f"{cond} K={len(cfgs)}" if cfgs else f"{cond} seed={c.seed} (in seed 0's batch)"
        else:
            label = f"{cond} seed={c.seed}"
        plan = JobPlan(num, label, [run_dir_of(x) for x in cfgs], [config_hash(x) for x in cfgs],
                       int(c.profile.total_timesteps), float(job_cost(c)), condition=cond)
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
    from armrepro.runs.done_record import read_done_or_none
    from armrepro.runs.identity import stale_reason

    done = read_done_or_none(run_dir / layout.DONE_FILE)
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
    estimated: bool = False  # eta_s is the prior estimate (nothing measured yet)
    finished_runs: list[str] = field(default_factory=list)  # runs finished since the last poll (labels)


class _JobListToLog(logging.Filter):
    """Hydra's per-job listing (``#24 : algo=td3 ...``) goes to a log file instead of the console."""

    LINE = re.compile(r"^\s*#\d+ : ")

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path
        self.loggers: tuple[str, ...] = ()  # the loggers it is attached to

    def filter(self, record: logging.LogRecord) -> bool:
        msg = record.getMessage()
        if not self.LINE.match(msg):
            return True
        try:
            with self.path.open("a") as f:
                f.write(msg.strip() + "\n")
        except OSError:
            pass
        return False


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

    def __init__(self, interval_s: float = 1.0, plain_interval_s: float = 5.0, eta_every_s: float = 60.0) -> None:
        self.interval_s = float(interval_s)
        self.plain_interval_s = float(plain_interval_s)
        self.eta_every_s = float(eta_every_s)  # without a terminal: a line with the ETA this often
        self.markers: str | None = None  # set in the parent; the jobs get it with the pickled callback
        self.live = False  # the parent redraws its line in place (stderr is a terminal)
        self.clear_job_lines = False  # the jobs' stderr is the parent's terminal: clear the line first
        self._parent_state: dict[str, Any] | None = None

    def __getstate__(self) -> dict[str, Any]:
        return {"interval_s": self.interval_s, "plain_interval_s": self.plain_interval_s, "eta_every_s": self.eta_every_s,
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
        n_workers = int(OmegaConf.select(config, "hydra.launcher.n_jobs", default=1) or 1)
        backend = str(OmegaConf.select(config, "backend", default="?"))
        prior = estimate_seconds([p.pending_cost() for p in plans], backend, n_workers) if plans else None
        joblog = Path(str(config.hydra.sweep.dir)).resolve() / JOB_LIST_LOG
        state: dict[str, Any] = {"plans": plans, "t0": t0, "stop": stop, "stream": stream, "prior": prior,
                                 "last": None, "done_reported": set(), "runs_reported": set(), "n_parallel": 1,
                                 "closed": False, "last_eta_line": time.perf_counter(),
                                 "filter": self._route_job_list(joblog, launcher.rpartition(".")[0])}
        self._parent_state = state
        if plans is not None:
            n_runs = sum(len(p.run_dirs) for p in plans)
            n_skip = sum(sum(p.skipped) for p in plans)
            profile = OmegaConf.select(config, "profile.name", default="?")
            print(f"[armrepro] sweep: profile {profile}, backend {backend}, {_n(n_runs, 'run')} in "
                  f"{_n(len(plans), 'job')} ({n_skip} finished earlier), estimate ~{format_duration(prior)} on "
                  f"{_n(n_workers, 'worker')}; job list -> {joblog}", file=stream, flush=True)
        for p in plans or []:
            state["runs_reported"].update(str(rd) for rd, sk in zip(p.run_dirs, p.skipped) if sk)
        thread = threading.Thread(target=self._poll_loop, name="sweep-progress", daemon=True)
        state["thread"] = thread
        thread.start()
        atexit.register(self._close, "stopped")
        if threading.current_thread() is threading.main_thread():
            state["sigint"] = signal.signal(signal.SIGINT, self._on_sigint)

    @staticmethod
    def _route_job_list(path: Path, launcher_module: str = "") -> _JobListToLog:
        """Send Hydra's per-job listing to ``path``: a filter on the launchers' loggers (``launcher_module``: the
        configured launcher's module, whose logger lists the jobs of Hydra's basic launcher).

        On the loggers, not on the root's handlers: a launcher configures Hydra's logging again
        (new handlers) before it lists the jobs.
        """
        flt = _JobListToLog(path)
        flt.loggers = (*LAUNCHER_LOGGERS, *([launcher_module] if launcher_module else []))
        for name in flt.loggers:
            logging.getLogger(name).addFilter(flt)
        return flt

    def _on_sigint(self, signum: int, frame: Any) -> None:
        """Ctrl-C: the "stopped" summary, markers removed, then KeyboardInterrupt (the jobs are ended)."""
        self._close("stopped")
        raise KeyboardInterrupt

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
        costs, fr, fr0, running, finished_labels, finished_runs = [], [], [], [], [], []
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
                    if str(rd) not in st.setdefault("runs_reported", set()):
                        st["runs_reported"].add(str(rd))
                        finished_runs.append(p.run_label(rd))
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
        estimated = eta is None and st.get("prior") is not None
        if estimated:  # nothing measured yet: the prior estimate, counted down
            eta = max(0.0, float(st["prior"]) - elapsed)
        return Snapshot(done, total, skipped, failed_jobs, failed_runs, running, gained, eta, finished_labels,
                        elsewhere, by_other, estimated, finished_runs)

    def _line(self, snap: Snapshot) -> str:
        st = self._parent_state
        assert st is not None
        elapsed = time.perf_counter() - st["t0"]
        rate = snap.steps_gained / elapsed if elapsed > 0 and snap.steps_gained > 0 else None
        return status_line(snap.runs_done, snap.runs_total, snap.skipped, snap.failed_jobs, snap.running,
                           rate, elapsed, snap.eta_s, snap.elsewhere, snap.estimated)

    def _poll_loop(self) -> None:
        st = self._parent_state
        assert st is not None
        stop = st["stop"]
        interval = self.interval_s if self.live else self.plain_interval_s
        while not stop.wait(interval):
            try:
                self.poll_once()
            except Exception:  # noqa: BLE001, S112 - a failed poll is retried, never fatal
                continue

    def poll_once(self) -> None:
        """One poll: redraw the line in place (a terminal, cut to its width) or write the plain lines."""
        st = self._parent_state
        assert st is not None
        snap = self.snapshot()
        if snap is None:
            return
        line = self._line(snap)
        if self.live:
            width = shutil.get_terminal_size((120, 24)).columns - 1  # the last column would wrap
            st["stream"].write("\r\x1b[K" + fit_line(PREFIX + line, width))
            st["stream"].flush()
        else:
            self._plain_lines(snap, line)

    def _plain_lines(self, snap: Snapshot, line: str) -> None:
        """Without a terminal: one line per finished run or failed job, and the whole line now and then."""
        st = self._parent_state
        assert st is not None
        stream = st["stream"]
        eta = line.split(" | ", 1)[0]
        for label in snap.finished_runs:
            stream.write(f"{PREFIX}run done: {label} ({snap.runs_done}/{snap.runs_total} runs done, {eta})\n")
        for label in snap.finished_labels:
            if label.endswith(" FAILED"):
                stream.write(f"{PREFIX}job failed: {label.removesuffix(' FAILED')} (see its error above)\n")
        now = time.perf_counter()
        if now - st["last_eta_line"] >= self.eta_every_s:
            st["last_eta_line"] = now
            stream.write(PREFIX + line + "\n")
        stream.flush()

    def _close(self, how: str) -> None:
        st = self._parent_state
        if st is None or st["closed"]:
            return
        st["closed"] = True
        if st.get("sigint") is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, st.pop("sigint"))  # Ctrl-C is the command's again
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
        elif snap is not None:  # the runs that finished since the last poll get their line too
            for label in snap.finished_runs:
                stream.write(f"{PREFIX}run done: {label} ({snap.runs_done}/{snap.runs_total} runs done)\n")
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
            if how == "stopped":
                msg = (f"stopped: {snap.runs_done} of {snap.runs_total} runs done, resume with the same command "
                       f"(finished runs are skipped, the others resume from their last checkpoint){held}, {failed}, "
                       f"wall time {format_duration(elapsed)}")
        else:
            msg = f"sweep {how}, wall time {format_duration(elapsed)}"
        stream.write(f"{PREFIX}{msg}\n")
        stream.flush()
        if self.markers:
            shutil.rmtree(self.markers, ignore_errors=True)
        flt = st.get("filter")
        if flt is not None:
            for name in flt.loggers:
                logging.getLogger(name).removeFilter(flt)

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
    """Write a marker; never creates the marker directory (a job ending after the sweep leaves none)."""
    try:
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
    "estimate_seconds",
    "eta_seconds",
    "fit_line",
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
