"""Stage ``train-reference``: the conditions of the backend comparison, trained with the other backend.

    python -m armrepro.stages.train_reference --profile paper --backend sb3 --algos td3 ddpg \\
        --strength 1.0 --n-seeds 16        # every option defaults to params.yaml (reference: ...)

Runs ``python -m armrepro -m`` (the ordinary training sweep) for the HER conditions ``--algos`` at
``--strength``, seeds ``0 .. n-seeds-1``, with ``backend=--backend``, into
``outputs/runs/<profile>-reference/<backend>`` (the ``backend-compare`` stage then sets them against the
main study's runs of the same conditions). Finished runs are skipped and crashed ones resume, as in
the train stage. With ``--n-seeds 0`` (the quick default) nothing is trained. Either way the
request is written to ``outputs/runs/<profile>-reference/reference.json``; before training, the
comparison's plan (``armrepro.study``: the runs the ``backend-compare`` stage reads) beside the runs.

``--backend batched`` trains each condition's ``profile.n_seeds`` seeds in one process (the
backend's unit of work); ``--n-seeds`` then only says how many of them the comparison uses.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from armrepro.algorithms import ALGORITHMS
from armrepro.cli.overrides import path_override
from armrepro.config import Backend
from armrepro.publish import tables
from armrepro.stages.common import parser, runs_root, write_meta
from armrepro.stages.defaults import StageParser
from armrepro.study.sweep import study_strengths

ALGOS = tuple(ALGORITHMS)  # every registered algorithm can be compared


def reference_root(outputs: str | Path, profile: str) -> Path:
    """Directory of the reference runs of ``profile``: ``outputs/runs/<profile>-reference``."""
    return runs_root(outputs, profile + tables.REFERENCE_SUFFIX)


def sweep_command(profile: str, backend: str, algos: list[str], strength: float, n_seeds: int,
                  out_root: Path, jobs: int) -> list[str]:
    """The ``python -m armrepro -m`` command line that trains the reference grid."""
    seeds = "0" if backend == Backend.batched.value else f"range(0,{n_seeds})"
    return [sys.executable, "-m", "armrepro", "-m", f"profile={profile}", f"backend={backend}",
            f"algo={','.join(algos)}", "her=true", f"strength={strength}", f"seed={seeds}",
            path_override("out_root", out_root), f"hydra.launcher.n_jobs={jobs}"]


def reference_overrides(algos: Sequence[str], strength: float, n_seeds: int,
                        overrides: Sequence[str] = ()) -> list[str]:
    """The overrides of the comparison's study: the HER conditions of ``algos`` at ``strength``, seeds 0 .. n-1."""
    return [f"algo={','.join(sorted(algos))}", "her=true", f"strength={strength}", f"seed=range(0,{n_seeds})",
            *overrides]


def add_reference_args(ap: StageParser) -> None:
    """The options that say which reference is wanted (shared with the backend-compare stage)."""
    ap.add_param("--backend", choices=[b.value for b in Backend], help="training backend of the reference runs")
    ap.add_param("--algos", nargs="+", choices=ALGOS, help="algorithms compared, each with HER")
    ap.add_param("--strength", type=float, help="muscle strength")
    ap.add_param("--n-seeds", type=int, help="reference seeds per condition (0 = none)")


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the training sweep's exit status."""
    ap = parser("python -m armrepro.stages.train_reference", __doc__.split("\n\n")[0], ("workers", "reference"),
                argv, backend_flag="--main-backend")
    add_reference_args(ap)
    a = ap.parse_args(argv)
    if a.n_seeds < 0:
        ap.error("--n-seeds must be >= 0")
    strengths = study_strengths(a.profile)
    if a.strength not in strengths:
        ap.error(f"--strength must be one of the {a.profile} study's muscle strengths "
                 f"{', '.join(f'{s:g}' for s in strengths)} (conf/sweep/strengths/{a.profile}.yaml)")
    root = reference_root(a.outputs, a.profile)
    root.mkdir(parents=True, exist_ok=True)
    request = {"profile": a.profile, "backend": a.backend, "algos": sorted(a.algos), "her": True,
               "strength": a.strength, "n_seeds": a.n_seeds}
    write_meta(root / tables.REFERENCE_REQUEST, request)
    if a.n_seeds == 0:
        print("train-reference: --n-seeds 0, no reference runs trained (set reference.n-seeds in params.yaml)")
        return 0
    # the comparison's plan (seeds 0 .. n-1; a batched sweep is of seed 0, whose job trains them all)
    from armrepro.study.expand import build_plan
    from armrepro.study.store import write_plan

    write_plan(build_plan(a.profile, [f"backend={a.backend}", path_override("out_root", root),
                                      *reference_overrides(a.algos, a.strength, a.n_seeds)]))
    cmd = sweep_command(a.profile, a.backend, sorted(a.algos), a.strength, a.n_seeds, root, a.jobs)
    print("train-reference: " + " ".join(cmd[1:]), flush=True)
    return subprocess.call(cmd)


def read_request(root: Path) -> dict | None:
    """The request recorded by :func:`main` in a reference root, or None."""
    try:
        return json.loads((root / tables.REFERENCE_REQUEST).read_text())
    except (OSError, json.JSONDecodeError):
        return None


if __name__ == "__main__":
    sys.exit(main())
