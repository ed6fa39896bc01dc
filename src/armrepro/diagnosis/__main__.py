"""python -m armrepro.diagnosis RUN_DIR... --out DIR: why DDPG-HER fails in some seeds, measured on finished runs.

RUN_DIR is a DDPG-HER run directory of either backend (``.../algo=ddpg/her=True/strength=S/seed=N``), a
directory holding such ``seed=*`` directories, or a glob of either. Each needs ``config.yaml``, ``done.json``,
``learning_curve.csv`` and ``final_state/`` (sb3: policy.pt, replay_buffer.npz, training_state.npz; batched:
seed_state.pt). ``--curves LABEL=CSV`` adds a published learning-curves table (``results/<profile>/eval/curves.csv``)
to the saturation-over-training comparison.
"""

from __future__ import annotations

import argparse
import glob
import shlex
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from armrepro.diagnosis.rundata import DiagnosisInputError


def expand(args: list[str]) -> list[Path]:
    """Run directories named by ``args`` (dirs, condition dirs with ``seed=*`` children, globs), sorted by seed."""
    found: list[Path] = []
    for a in args:
        hits = sorted(glob.glob(a)) or [a]
        for h in map(Path, hits):
            if not h.exists():
                raise DiagnosisInputError(f"{h}: no such file or directory")
            seeds = sorted(h.glob("seed=*")) if h.is_dir() and not (h / "config.yaml").exists() else []
            found += [s for s in seeds if s.is_dir()] or [h]
    uniq = list(dict.fromkeys(p.resolve() for p in found))
    return sorted(uniq, key=lambda p: (str(p.parent), int(p.name.split("=")[1]) if p.name.startswith("seed=") else 0))


def _curves_arg(text: str) -> tuple[str, Path]:
    label, sep, path = text.partition("=")
    if not sep or not label or not path:
        raise argparse.ArgumentTypeError(f"--curves wants LABEL=CSV, got {text!r}")
    return label, Path(path)


def parse(argv: list[str] | None) -> argparse.Namespace:
    """The command line."""
    from armrepro.cli.overrides import CliParser  # errors: one line, exit status 1, the closest option

    ap = CliParser(prog="python -m armrepro.diagnosis", description=__doc__.split("\n\n")[0],
                                 epilog="example: python -m armrepro.diagnosis "
                                        "'outputs/runs/paper-reference/sb3/algo=ddpg/her=True/strength=1.0' --out diag")
    ap.add_argument("runs", nargs="+", help="run directories, condition directories or globs")
    ap.add_argument("--out", required=True, type=Path, help="directory for the tables, summary and figure")
    ap.add_argument("--label", default=None, help="name of these runs' study in the tables (default: backend)")
    ap.add_argument("--curves", action="append", type=_curves_arg, default=[], metavar="LABEL=CSV",
                    help="another study's learning-curves CSV for the saturation-over-training comparison")
    ap.add_argument("--drive-reaches", type=int, default=100,
                    help="reaches per arm when driving each final actor on the rigid and the clamp arm (0: skip)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the relabel sample and the drive's exploration")
    return ap.parse_args(argv)


def _episodes(row: dict, per_ep: np.ndarray, run: object, label: str) -> pd.DataFrame:
    starts = [int(run.first_step + e[0]) for e in run.episodes]  # type: ignore[attr-defined]
    p_random = float(run.cfg.algo.random_exploration)  # type: ignore[attr-defined]
    return pd.DataFrame({"study": label, "seed": row["seed"], "trained": row["trained"], "step": starts,
                         "buffer_all_sat_share": per_ep,
                         "policy_all_sat_share": np.clip(per_ep / (1.0 - p_random), 0.0, 1.0)})


def run(argv: list[str] | None = None) -> int:
    """Measure, tabulate, write; returns the exit status."""
    from tqdm import tqdm

    from armrepro.diagnosis import curves as cv
    from armrepro.diagnosis.drive import compare_stops
    from armrepro.diagnosis.measure import measure
    from armrepro.diagnosis.rundata import load_run
    from armrepro.diagnosis.write import write_all

    a = parse(argv)
    dirs = expand(a.runs)
    for label, path in a.curves:
        if not path.is_file():
            raise DiagnosisInputError(f"{path}: no such file (--curves {label}=...)")
    loaded = [load_run(d) for d in tqdm(dirs, desc="reading runs", unit="run", leave=False)]
    label = a.label or loaded[0].backend
    rows, eps, curve_parts = [], [], []
    for r in tqdm(loaded, desc="measuring", unit="run"):
        row, per_ep = measure(r, a.seed)
        if a.drive_reaches > 0:
            row |= compare_stops(r, a.drive_reaches, a.seed)
        rows.append(row)
        eps.append(_episodes(row, per_ep, r, label))
        curve_parts.append(r.curve.assign(algo="ddpg", her=True, strength=float(r.cfg.strength), seed=r.seed))
    env, dt = loaded[0].cfg.env, float(loaded[0].cfg.arm.dt)
    n_steps = int(round(float(env.timeout) / dt))
    studies = [(label, pd.concat(curve_parts, ignore_index=True))]
    studies += [(lab, cv.ddpg_her(pd.read_csv(p))) for lab, p in a.curves]
    shares, per_run = [], []
    for lab, c in studies:
        if c.empty:
            raise DiagnosisInputError(f"--curves {lab}: no DDPG-HER rows")
        m = cv.mark(c, n_steps, float(env.step_reward), float(env.activation_weight))
        shares.append(cv.share_over_training(m, lab))
        per_run.append(cv.per_run(m, lab))
    command = "python -m armrepro.diagnosis " + " ".join(shlex.quote(x) for x in (argv if argv is not None
                                                                                   else sys.argv[1:]))
    paths = write_all(a.out, pd.DataFrame(rows), pd.concat(eps, ignore_index=True),
                      pd.concat(shares, ignore_index=True), pd.concat(per_run, ignore_index=True), command, label)
    print(f"diagnosis: {len(rows)} runs -> " + ", ".join(str(p) for p in paths))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point: a bad input is one line on stderr and exit status 1 (the project's CLIs' convention)."""
    try:
        return run(argv)
    except DiagnosisInputError as err:
        print(f"diagnosis: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
