"""Retrain published seeds with the current code and compare them with the published learning curves.

    python -m armrepro.publish.reproduce [--results results/paper] [--seed 0] [--strengths 1.0 0.5]
        [--out outputs/reproduce] [--jobs 2]

For every condition of the published study (its ``eval/curves.csv``) at each of ``--strengths``, this
trains seed ``--seed`` alone on the published profile and backend (``python -m armrepro profile=…
backend=… algo=… her=… strength=… seed=… out_root=--out``; a batched seed trained alone equals the
same seed trained in its condition's batch, ``tests/test_batched.py``) and compares every checkpoint
of its learning curve with the published one, at the precision the tables are written with (10
significant digits). It is the second half of the evidence that a refactor of the training path
changed no number (:mod:`armrepro.runs.equivalence`; the first is ``tests/test_golden.py``).

Exit 0 when every retrained seed equals its published curve, 1 otherwise; the table printed names the
first checkpoint and column that differ. Training resumes: a finished run under ``--out`` is reused.
When the current code fingerprint is not the runs' and every seed equals, the ``Equivalence`` row to
add to :data:`armrepro.runs.equivalence.EQUIVALENT` is printed. ``--out`` gets ``reproduce.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import pandas as pd

#: the columns of a learning curve that are results (wall and CPU seconds are costs)
COMPARED = ("step", "n_reaches", "fraction_success", "ttt_median", "ttt_q25", "ttt_q75", "mean_return")
DIGITS = 10  # significant digits of the published tables (float_format "%.10g")


@dataclass(frozen=True)
class Reproduced:
    """One retrained seed against its published curve."""

    algo: str
    her: bool
    strength: float
    seed: int
    checkpoints: int  # checkpoints compared
    identical: bool
    first_difference: str  # "" when identical, else "step S, COLUMN: published P, now N"
    wall_s: float  # training wall time of this run (0 when it was already trained)


def _rounded(x: float) -> float:
    """``x`` as the published tables hold it (10 significant digits; NaN stays NaN)."""
    return float(f"{x:.{DIGITS}g}") if not (isinstance(x, float) and math.isnan(x)) else math.nan


def compare_curves(published: pd.DataFrame, now: pd.DataFrame) -> tuple[int, str]:
    """(checkpoints compared, the first difference or "") of a retrained learning curve against the published
    rows of the same run, column by column over :data:`COMPARED`."""
    pub = published.sort_values("step").reset_index(drop=True)
    cur = now.sort_values("step").reset_index(drop=True)
    if len(pub) != len(cur):
        return min(len(pub), len(cur)), f"{len(cur)} checkpoints, published {len(pub)}"
    for i in range(len(pub)):
        for col in COMPARED:
            p, n = _rounded(float(pub.at[i, col])), _rounded(float(cur.at[i, col]))
            if not (p == n or (math.isnan(p) and math.isnan(n))):
                return len(pub), f"step {int(pub.at[i, 'step'])}, {col}: published {p:.{DIGITS}g}, now {n:.{DIGITS}g}"
    return len(pub), ""


def _curve_of(out: Path, algo: str, her: bool, strength: float, seed: int) -> Path | None:
    """The learning curve the training command wrote under ``out`` (None: not finished)."""
    rel = f"algo={algo}/her={her}/strength={strength}/seed={seed}"
    hits = [p for p in out.rglob("done.json") if p.parent.as_posix().endswith(rel)]
    return hits[0].parent / "learning_curve.csv" if len(hits) == 1 else None


def _machine() -> str:
    """This machine in one line: CPU, cores, OS (from :func:`armrepro.publish.publish.machine`)."""
    from armrepro.publish.publish import machine

    m = machine()
    return f"{m['cpu']}, {m['cores']} cores, {m['os']}"


def main(argv: list[str] | None = None) -> int:
    """Retrain, compare, print the table; 0 when every seed equals its published curve."""
    from armrepro.cli.overrides import CliParser, fail
    from armrepro.runs.equivalence import same_code
    from armrepro.runs.identity import code_fingerprint

    ap = CliParser("python -m armrepro.publish.reproduce", description=__doc__.split("\n\n")[0])
    ap.add_argument("--results", default="results/paper", help="the published study (its stamp.json and eval/)")
    ap.add_argument("--seed", type=int, default=0, help="the seed retrained of every condition")
    ap.add_argument("--strengths", type=float, nargs="+", default=None,
                    help="strengths to retrain (default: every published strength)")
    ap.add_argument("--out", default="outputs/reproduce", help="where the retrained runs and reproduce.json go")
    ap.add_argument("--jobs", type=int, default=2, help="trainings at once (one per core)")
    a = ap.parse_args(argv)
    results = Path(a.results)
    stamp_path, curves_path = results / "stamp.json", results / "eval" / "curves.csv"
    for p in (stamp_path, curves_path):
        if not p.is_file():
            fail(ap.prog, f"{p}: not found (--results names a published study, e.g. results/paper)")
    if a.jobs < 1 or a.seed < 0:
        fail(ap.prog, "--jobs must be >= 1 and --seed >= 0")
    stamp = json.loads(stamp_path.read_text())
    profile, backend, runs_fp = stamp["profile"], stamp["backend"], stamp.get("runs_code_fingerprint")
    curves = pd.read_csv(curves_path)
    curves = curves[curves["seed"] == a.seed]
    strengths = sorted(set(curves["strength"])) if a.strengths is None else list(a.strengths)
    conds = sorted({(str(r.algo), bool(r.her)) for r in curves.itertuples()})
    todo = [(al, h, float(s)) for al, h in conds for s in strengths]
    missing = [t for t in todo if curves[(curves["algo"] == t[0]) & (curves["her"] == t[1])
                                        & (curves["strength"] == t[2])].empty]
    if not todo or missing:
        fail(ap.prog, f"{curves_path}: no published curve of seed {a.seed} for "
                + (", ".join(f"{al} her={h} strength={s}" for al, h, s in missing) or "any condition"))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"reproduce: {len(todo)} runs (seed {a.seed}, profile {profile}, backend {backend}) on {_machine()}; "
          f"code {code_fingerprint()['id']}, published runs' code {runs_fp}", flush=True)
    walls = _train_all(todo, a.seed, profile, backend, out, a.jobs)
    rows = []
    for al, h, s in todo:
        cur = _curve_of(out, al, h, s, a.seed)
        pub = curves[(curves["algo"] == al) & (curves["her"] == h) & (curves["strength"] == s)]
        if cur is None:
            rows.append(Reproduced(al, h, s, a.seed, 0, False, "training did not finish (see its log)", walls[(al, h, s)]))
            continue
        n, diff = compare_curves(pub, pd.read_csv(cur))
        rows.append(Reproduced(al, h, s, a.seed, n, not diff, diff, walls[(al, h, s)]))
    print(pd.DataFrame([asdict(r) for r in rows]).to_string(index=False))
    fp = code_fingerprint()["id"]
    ok = all(r.identical for r in rows)
    (out / "reproduce.json").write_text(json.dumps(
        {"results": results.as_posix(), "profile": profile, "backend": backend, "code_fingerprint": fp,
         "runs_code_fingerprint": runs_fp, "machine": _machine(), "identical": ok,
         "runs": [asdict(r) for r in rows]}, indent=1) + "\n")
    print(f"reproduce: {sum(r.identical for r in rows)}/{len(rows)} retrained seeds equal their published curves "
          f"at every checkpoint -> {out / 'reproduce.json'}")
    if ok and not same_code(fp, runs_fp):
        print("reproduce: add to armrepro.runs.equivalence.EQUIVALENT, with the golden test's result:\n"
              f'    Equivalence(new="{fp}", old="{runs_fp}", commit="<this commit>", evidence="python -m '
              f'armrepro.publish.reproduce --seed {a.seed}: {len(rows)}/{len(rows)} seeds equal ({_machine()}, '
              f'{time.strftime("%Y-%m-%d")}); tests/test_golden.py and tests/test_config_hashes.py pass")')
    return 0 if ok else 1


def _train_all(todo: list[tuple[str, bool, float]], seed: int, profile: str, backend: str, out: Path,
               jobs: int) -> dict[tuple[str, bool, float], float]:
    """Train every run of ``todo`` (``jobs`` at once, costliest first: HER, then TD3); {run: wall seconds}."""
    queue = sorted(todo, key=lambda t: (not t[1], t[0] != "td3"))
    walls: dict[tuple[str, bool, float], float] = {}
    running: list[tuple[tuple[str, bool, float], subprocess.Popen[bytes], float]] = []
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        _drain(queue, running, walls, seed, profile, backend, out, logs, jobs)
    finally:  # an interrupt or a kill stops the trainings too (each resumes from its checkpoint next time)
        for _, proc, _ in running:
            proc.terminate()
        for _, proc, _ in running:
            proc.wait()
        signal.signal(signal.SIGTERM, previous)
    return walls


def _exit_on_sigterm(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def _drain(queue: list[tuple[str, bool, float]],
           running: list[tuple[tuple[str, bool, float], subprocess.Popen[bytes], float]],
           walls: dict[tuple[str, bool, float], float], seed: int, profile: str, backend: str, out: Path,
           logs: Path, jobs: int) -> None:
    """Start the trainings of ``queue``, ``jobs`` at once, until all have ended; their wall seconds in ``walls``."""
    while queue or running:
        while queue and len(running) < jobs:
            t = queue.pop(0)
            if _curve_of(out, *t, seed) is not None:
                walls[t] = 0.0
                continue
            al, h, s = t
            cmd = [sys.executable, "-m", "armrepro", f"profile={profile}", f"backend={backend}", f"algo={al}",
                   f"her={str(h).lower()}", f"strength={s}", f"seed={seed}", f"out_root={out.as_posix()}"]
            log = (logs / f"{al}-her={h}-strength={s}-seed={seed}.log").open("wb")
            running.append((t, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT), time.monotonic()))
        for item in list(running):
            t, proc, t0 = item
            if proc.poll() is not None:
                walls[t] = round(time.monotonic() - t0, 1)
                running.remove(item)
                print(f"reproduce: {t[0]} her={t[1]} strength={t[2]} seed {seed}: "
                      f"{'trained' if proc.returncode == 0 else f'failed (exit {proc.returncode})'} in {walls[t]:.0f} s",
                      flush=True)
        time.sleep(0.5)


if __name__ == "__main__":
    sys.exit(main())
