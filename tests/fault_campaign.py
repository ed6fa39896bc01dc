"""Kill campaign: SIGKILL a real training sweep at random moments, rerun it, compare with an uninterrupted one.

    python tests/fault_campaign.py --backend sb3 --kills 10 --out /tmp/campaign
    python tests/fault_campaign.py --backend batched --kills 10 --out /tmp/campaign

1. An uninterrupted sweep of the smoke grid (``python -m armrepro -m profile=smoke``) is the reference,
   and its wall time T.
2. The same sweep is started in another root and SIGKILLed (its whole process group) after a
   random delay in [1 s, the time the unfinished runs still need (T times their share) + 10 s],
   until it was killed ``--kills`` times or it finished; each kill is followed by the same
   command again, which resumes. Finally it runs to the end.
3. Every run is compared with the reference: learning curve (without timings), policy weights,
   the final evaluation's reaches and steps, done.json's results. Leftover checkpoints and temp
   files are counted.

Prints one summary line per kill and a final table; exits 1 if any run differs. Not a test
(minutes of training); the fast and slow fault tests are ``tests/test_fault_resume.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch as th

from armrepro.logs import read_reach_log
from armrepro.runs import layout, load_controller

RESULT_FIELDS = ("config_hash", "code_fingerprint", "run", "condition", "steps", "fraction_success",
                 "ttt_median", "trained")


EXTRA: list[str] = []  # overrides from --steps


def sweep_cmd(root: Path, backend: str) -> list[str]:
    """The smoke-grid sweep into ``root``."""
    return [sys.executable, "-m", "armrepro", "-m", "profile=smoke", f"backend={backend}",
            f"out_root={root}", "progress_bar=false", *EXTRA]


def run_sweep(root: Path, backend: str, kill_after: float | None) -> tuple[float, bool]:
    """(wall seconds, killed?) of one sweep, SIGKILLed after ``kill_after`` s if still running."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(sweep_cmd(root, backend), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        proc.wait(timeout=kill_after)
        if proc.returncode != 0:
            raise SystemExit(f"sweep failed with exit code {proc.returncode}: {' '.join(sweep_cmd(root, backend))}")
        return time.perf_counter() - t0, False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return time.perf_counter() - t0, True


def run_dirs(root: Path) -> dict[str, Path]:
    """{relpath: run directory} of every run with a done.json."""
    return {str(p.parent.relative_to(root)): p.parent for p in sorted(root.rglob(layout.DONE_FILE))}


def differences(a: Path, b: Path) -> list[str]:
    """What differs between two finished runs (empty = bit-identical results)."""
    out = []
    ca, cb = (pd.read_csv(d / layout.CURVE_FILE).drop(columns=["wall_s", "cpu_s"]) for d in (a, b))
    if not ca.equals(cb):
        out.append("curve")
    wa, wb = (load_controller(d).policy.state_dict() for d in (a, b))
    if any(not th.equal(v, wb[n]) for n, v in wa.items()):
        out.append("weights")
    la, lb = (read_reach_log(d / layout.EVAL_LOG_FILE) for d in (a, b))
    if not (la.reaches.equals(lb.reaches) and la.steps.equals(lb.steps)):
        out.append("final evaluation log")
    da, db = (json.loads((d / layout.DONE_FILE).read_text()) for d in (a, b))
    if any(json.dumps(da[k]) != json.dumps(db[k]) for k in RESULT_FIELDS):  # NaN-aware
        out.append("done.json results")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", choices=["sb3", "batched"], default="sb3")
    ap.add_argument("--kills", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="seed of the random kill times")
    ap.add_argument("--out", type=Path, default=Path("/tmp/armrepro-fault-campaign"))
    ap.add_argument("--steps", type=int, default=400,
                    help="training steps per run (checkpoints every 200; smoke: 400)")
    args = ap.parse_args(argv)
    if args.steps != 400:
        EXTRA.extend([f"profile.total_timesteps={args.steps}", "profile.eval_every=200"])
    rng = np.random.default_rng(args.seed)
    ref_root, root = args.out / f"{args.backend}-ref", args.out / f"{args.backend}-killed"
    for r in (ref_root, root):
        if r.exists():
            raise SystemExit(f"{r} exists: choose another --out")
    t_ref, _ = run_sweep(ref_root, args.backend, None)
    print(f"reference sweep: {t_ref:.0f} s, {len(run_dirs(ref_root))} runs", flush=True)
    n_ref = len(run_dirs(ref_root))
    kills = 0
    while kills < args.kills:
        left = 1.0 - len(run_dirs(root)) / n_ref
        delay = float(rng.uniform(1.0, t_ref * left + 10.0))
        wall, killed = run_sweep(root, args.backend, delay)
        kills += killed
        print(f"kill {kills}/{args.kills}: after {delay:.1f} s -> {'killed' if killed else 'finished first'}, "
              f"{len(run_dirs(root))} runs finished so far", flush=True)
        if not killed:
            break
    wall, _ = run_sweep(root, args.backend, None)
    print(f"final rerun: {wall:.0f} s", flush=True)
    ref, got = run_dirs(ref_root), run_dirs(root)
    resumed = sum("resumed from step" in (d / layout.TRAIN_LOG_FILE).read_text() for d in got.values())
    diff = {k: differences(ref[k], got[k]) for k in ref if k in got}
    missing = sorted(set(ref) - set(got))
    leftovers = [p for p in root.rglob("*") if p.name == layout.CHECKPOINT_DIR or ".tmp" in p.name]
    same = sum(not v for v in diff.values())
    print(f"\nbackend {args.backend}: {kills} kills; {len(got)}/{len(ref)} runs finished, {resumed} of them "
          f"resumed from a checkpoint; {same}/{len(ref)} bit-identical to the uninterrupted sweep; "
          f"{len(leftovers)} leftover checkpoint/temp paths")
    for k, v in diff.items():
        if v:
            print(f"  DIFFERS {k}: {', '.join(v)}")
    for k in missing:
        print(f"  MISSING {k}")
    return 0 if same == len(ref) and not missing and not leftovers else 1


if __name__ == "__main__":
    sys.exit(main())
