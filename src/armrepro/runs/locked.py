"""Train runs under their run locks (:mod:`armrepro.runs.lock`): what every caller of the driver uses.

:func:`train_locked` locks each run before the driver reads its directory (skip, resume) and
frees it once its ``done.json`` is written (or the training failed). A run another live process
holds is not trained: ``seed 4 is being trained by another process (pid N, host H); skipped``,
and it is returned as :class:`Elsewhere`. A stale lock (its process gone, its host rebooted) is
taken over and said so. With backend ``batched`` every seed of the batch is locked, and the seeds
held elsewhere are left out (a seed's result does not depend on the seeds beside it); with
``sb3`` each run is locked only while it trains.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from armrepro.config import Backend, Config
from armrepro.runs import layout, lock


@dataclass(frozen=True)
class Elsewhere:
    """A run this process skipped because another process holds its lock."""

    run_dir: Path
    config_hash: str
    seed: int
    holder: lock.Holder | None

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (the sweep's job markers)."""
        who = self.holder.describe() if self.holder else "unknown process"
        return {"run_dir": str(self.run_dir.resolve()), "config_hash": self.config_hash, "seed": self.seed, "holder": who}


def _say(msg: str) -> None:
    print(f"[armrepro] {msg}", file=sys.stderr, flush=True)


def refusal(seed: int, holder: lock.Holder | None, run_dir: Path) -> str:
    """The line said for a run held by another process."""
    who = holder.describe() if holder else "its lock record is unreadable"
    return f"seed {seed} is being trained by another process ({who}); skipped -> {run_dir}"


def takeover(seed: int, held: lock.RunLock) -> str | None:
    """The line said when a stale lock was taken over (None when there was none)."""
    if held.took_over is None:
        return None
    old, why = held.took_over
    was = f"pid {old.pid}, host {old.host}, since {old.started}" if old else "unreadable record"
    return f"seed {seed}: took over a stale run lock ({was}): {why} -> {held.path}"



def lock_runs(cfgs: Sequence[Config], dirs: Sequence[Path], stack: ExitStack) -> tuple[list[int], list[Elsewhere]]:
    """Lock each run (released when ``stack`` closes): (indices locked, runs held elsewhere)."""
    from armrepro.runs.identity import config_hash

    got, elsewhere = [], []
    for i, (c, rd) in enumerate(zip(cfgs, dirs)):
        try:
            held = stack.enter_context(lock.acquire(rd))
        except lock.RunLocked as e:
            _say(refusal(int(c.seed), e.holder, rd))
            elsewhere.append(Elsewhere(rd, config_hash(c), int(c.seed), e.holder))
            continue
        note = takeover(int(c.seed), held)
        if note:
            _say(note)
        got.append(i)
    return got, elsewhere


def resume_step(cfgs: Sequence[Config], dirs: Sequence[Path]) -> int | None:
    """The step the driver resumes the unfinished runs from: their newest common checkpoint (None: none)."""
    from armrepro.runs.artifacts import complete_checkpoints
    from armrepro.runs.done_record import read_done_or_none
    from armrepro.runs.identity import code_fingerprint, config_hash, stale_reason

    fp = code_fingerprint()["id"]
    common: set[int] | None = None
    for c, rd in zip(cfgs, dirs):
        done = read_done_or_none(rd / layout.DONE_FILE)
        if done is not None and (stale_reason(done, config_hash(c)) is None or c.keep_stale):
            continue  # finished: the driver skips it
        steps = set(complete_checkpoints(rd, f"{config_hash(c)}.{fp}"))
        common = steps if common is None else common & steps
    return max(common) if common else None


def resume_note(cfgs: Sequence[Config], dirs: Sequence[Path]) -> str | None:
    """``resuming td3 her=true strength=1.0 seed 0 from step 2000 ...`` when the runs resume, else None."""
    step = resume_step(cfgs, dirs) if cfgs else None
    if step is None:
        return None
    c = cfgs[0]
    seeds = ", ".join(str(x.seed) for x in cfgs)
    plural = "s" if len(cfgs) > 1 else ""
    what = f"{c.algo.name} her={str(c.her.enabled).lower()} strength={float(c.strength)} seed{plural} {seeds}"
    return f"resuming {what} from step {step} of {c.profile.total_timesteps} (its last checkpoint) -> {dirs[0].parent}"


def train_locked(cfgs: Sequence[Config], run_dirs: Sequence[str | Path] | None = None,
                 progress: bool = False) -> tuple[list[dict[str, Any]], list[Elsewhere]]:
    """``driver.train_runs`` of the runs this process can lock: (their results, the runs held elsewhere).

    ``run_dirs`` defaults to each config's own directory (its variant recorded, as the driver does).
    """
    from armrepro.runs.driver import train_runs
    from armrepro.runs.identity import claim_variant, run_dir_of

    cfgs = list(cfgs)
    if run_dirs is None:
        for c in cfgs:
            claim_variant(c)
        run_dirs = [run_dir_of(c) for c in cfgs]
    dirs = [Path(r) for r in run_dirs]
    if len(dirs) != len(cfgs):
        raise ValueError("need one run directory per config")
    if cfgs and cfgs[0].backend == Backend.sb3 and len(cfgs) > 1:  # one at a time: lock only what trains
        results, elsewhere = [], []
        for c, d in zip(cfgs, dirs):
            r, e = train_locked([c], [d], progress)
            results += r
            elsewhere += e
        return results, elsewhere
    with ExitStack() as stack:
        got, elsewhere = lock_runs(cfgs, dirs, stack)
        note = resume_note([cfgs[i] for i in got], [dirs[i] for i in got])
        if note:
            _say(note)
        results = train_runs([cfgs[i] for i in got], [dirs[i] for i in got], progress) if got else []
    return results, elsewhere


__all__ = ["Elsewhere", "lock_runs", "refusal", "resume_note", "resume_step", "takeover", "train_locked"]
