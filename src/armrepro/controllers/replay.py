"""Replay a trained controller on N reaches: MCAP log, animated GIF and a table of the outcomes.

    python -m armrepro.controllers.replay RUN_DIR [--reaches N] [--radius R] [--replay-strength S] [--out DIR] [--replay-seed K]
                              [--force]
    python -m armrepro.controllers.replay --algo td3 --her true --strength 1 --seed 0 [--profile quick] [--backend batched]

The run is named by its directory or by its fields, spelled as training overrides
(:mod:`armrepro.controllers.named_run`). Exploration is off (``predict(deterministic=True)``, or the exported
ONNX actor with ``--onnx``). The environment is the run's (``env_kwargs`` of its ``config.yaml``)
with the target radius [m] and muscle strength overridden if given (``--radius``,
``--replay-strength``), hard-reset once with the seed (``--replay-seed``), and the arm continues
from reach to reach, as in training and evaluation (:func:`armrepro.runs.evaluation.run_reaches`).
The default seed is the run's evaluation seed: with the default radius and strength the first
reaches are those of the run's ``final_eval.mcap``. (``--strength`` and ``--seed`` name the run.)

Writes into ``--out`` (default ``outputs/replays/<profile>/<backend>[/<variant>]/algo=…/her=…/strength=…/seed=…``,
the run's path under ``outputs/runs`` mirrored: never inside the run tree, which DVC tracks):
``replay.mcap`` (the channels of the evaluation logs, :mod:`armrepro.logs`; open it in Foxglove) and
``replay.gif`` (the arm from above, :mod:`armrepro.controllers.animation`), and prints one row per reach:
success, time to target, start and closest distance to the target. An existing ``replay.mcap`` or
``replay.gif`` is replaced only with ``--force``, and nothing is written through a symlinked
directory (``armrepro.controllers.output_guard``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from armrepro.runs import layout

MCAP_FILE = "replay.mcap"
GIF_FILE = "replay.gif"
#: Directory under the outputs root that mirrors ``outputs/runs`` with each run's replay.
REPLAYS_DIR = "replays"
DEFAULT_REACHES = 10
REPLAY_METADATA = "armrepro.replay"

__all__ = ["DEFAULT_REACHES", "GIF_FILE", "MCAP_FILE", "REPLAYS_DIR", "default_out_dir", "ReplayResult", "format_table", "main", "replay",
           "reach_table"]


@dataclass(frozen=True)
class ReplayResult:
    """Paths written by :func:`replay`, the per-reach rows of ``run_reaches`` and the GIF frame count."""

    mcap_path: Path
    gif_path: Path | None
    reaches: pd.DataFrame
    table: pd.DataFrame
    n_frames: int
    settings: dict[str, Any]


def _check_args(n_reaches: int, radius: float | None, strength: float | None, every: int, dpi: int) -> None:
    if n_reaches < 1:
        raise ValueError(f"the number of reaches must be >= 1, got {n_reaches}")
    if radius is not None and not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"the target radius must be a positive length in metres, got {radius}")
    if strength is not None and not (math.isfinite(strength) and strength > 0):
        raise ValueError(f"the muscle strength factor must be > 0, got {strength}")
    if every < 1:
        raise ValueError(f"every must be >= 1 control step, got {every}")
    if dpi < 10:
        raise ValueError(f"dpi must be >= 10, got {dpi}")


def reach_table(reaches: pd.DataFrame, steps: pd.DataFrame) -> pd.DataFrame:
    """One row per reach for the terminal: success, time to target [s], distances to the target [cm]."""
    rows = []
    for r in reaches.to_dict("records"):
        s = steps[steps["reach"] == r["reach"]]
        d = np.hypot(s["hand_x"].to_numpy() - r["target_x"], s["hand_y"].to_numpy() - r["target_y"])
        rows.append({
            "reach": int(r["reach"]),
            "success": "yes" if r["success"] else "no",
            "time to target [s]": f"{r['time_to_target']:.2f}" if r["success"] else "-",
            "start dist [cm]": f"{100 * d[0]:.1f}",
            "closest [cm]": f"{100 * d.min():.1f}",
            "final dist [cm]": f"{100 * d[-1]:.1f}",
            "radius [cm]": f"{100 * r['radius']:.2f}",
            "return": f"{r['return']:.2f}",
        })
    return pd.DataFrame(rows)


def format_table(table: pd.DataFrame) -> str:
    """The reach table as GitHub markdown (as printed by the CLI)."""
    return table.to_markdown(index=False, disable_numparse=True, colalign=["right"] * table.shape[1])


def _policy(run_dir: Path, onnx_path: Path | None) -> tuple[Any, str]:
    if onnx_path is not None:
        from armrepro.controllers.export import OnnxActor

        actor = OnnxActor(onnx_path)
        return actor, f"onnx:{onnx_path}"
    from armrepro.runs import load_controller

    model = load_controller(run_dir)
    return (lambda obs: model.predict(obs, deterministic=True)[0]), "torch:model.zip"


def default_out_dir(run_dir: str | Path) -> Path:
    """Where a run's replay goes by default: its path under ``outputs/runs`` mirrored under ``outputs/replays``."""
    return layout.derived_dir(run_dir, REPLAYS_DIR)


def replay(
    run_dir: str | Path,
    n_reaches: int = DEFAULT_REACHES,
    radius: float | None = None,
    strength: float | None = None,
    out_dir: str | Path | None = None,
    seed: int | None = None,
    every: int = 2,
    dpi: int = 100,
    gif: bool = True,
    onnx_path: str | Path | None = None,
    force: bool = False,
) -> ReplayResult:
    """Run the controller of ``run_dir`` on ``n_reaches`` reaches; write MCAP (+ GIF); radius in m.

    ``out_dir`` defaults to :func:`default_out_dir` (ValueError for a run outside an ``outputs/runs`` tree).
    ``armrepro.controllers.output_guard.OutputRefused`` (before any work) when ``replay.mcap`` or ``replay.gif``
    exists there (unless ``force``), or the directory is (or lies under) a symlink or is a file.
    """
    from armrepro.controllers.output_guard import check_outputs

    _check_args(n_reaches, radius, strength, every, dpi)
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no such run directory")
    if not (run_dir / layout.MODEL_FILE).exists() and onnx_path is None:
        raise FileNotFoundError(f"{run_dir / layout.MODEL_FILE} not found: {run_dir} holds no trained "
                                "controller (not a run directory, or its training has not finished)")
    if onnx_path is not None and not Path(onnx_path).is_file():
        raise FileNotFoundError(f"{onnx_path}: no such ONNX file")
    out = Path(out_dir) if out_dir is not None else default_out_dir(run_dir)
    # a default directory: no symlink from <outputs>/replays down; one the user named: itself
    root = layout.runs_tree_of(run_dir).parent / REPLAYS_DIR if out_dir is None else None  # type: ignore[union-attr]
    check_outputs([out / MCAP_FILE, *([out / GIF_FILE] if gif else [])], force, root, "replay")

    import torch

    from armrepro.controllers.animation import render_gif, replay_title
    from armrepro.config import env_kwargs
    from armrepro.runs import load_run_config
    from armrepro.runs.evaluation import run_reaches
    from armrepro.logs import ReachLogWriter, read_reach_log
    from armrepro.runs.identity import config_dict, run_key
    from armrepro.runs.schedule import eval_seed
    from armrepro.task import ArmReachEnv

    cfg = load_run_config(run_dir)
    torch.set_num_threads(int(cfg.torch_threads))
    kwargs = env_kwargs(cfg) if radius is None else env_kwargs(cfg, target_radius=float(radius))
    if strength is not None:
        kwargs["strength"] = float(strength)
    env = ArmReachEnv(**kwargs)
    seed = eval_seed(cfg.seed) if seed is None else int(seed)
    if seed < 0:
        raise ValueError(f"the seed must be >= 0, got {seed}")
    policy, controller = _policy(run_dir, None if onnx_path is None else Path(onnx_path))

    out.mkdir(parents=True, exist_ok=True)
    mcap_path = out / MCAP_FILE
    part = out / (MCAP_FILE + ".part")  # written, read back, then moved into place
    key = run_key(cfg)
    settings = {"run": key.relpath, "condition": key.condition, "n_reaches": int(n_reaches),
                "target_radius": env.target_radius, "strength": float(env.params.strength),
                "trained_strength": float(cfg.strength), "seed": seed, "controller": controller}
    from armrepro.runs.done_record import read_done_or_empty

    done = read_done_or_empty(run_dir / layout.DONE_FILE)  # only its config hash goes into the log
    meta = {
        "config": {k: json.dumps(v) for k, v in config_dict(cfg).items()},
        "run": {"relpath": key.relpath, "config_hash": str(done.get("config_hash", ""))},
        REPLAY_METADATA: {k: str(v) for k, v in settings.items()},
    }
    with ReachLogWriter(part, metadata=meta, upper_arm_length=env.params.upper_arm_length,
                        forearm_length=env.params.endpoint_from_elbow) as writer:
        reaches = run_reaches(policy, env, n_reaches, seed, log=writer)
    log = read_reach_log(part)
    os.replace(part, mcap_path)
    table = reach_table(reaches, log.steps)

    gif_path, n_frames = None, 0
    if gif:
        gif_path = out / GIF_FILE
        title = replay_title(key.condition, float(cfg.strength), key.seed, env.params.strength, env.target_radius, seed)
        n_frames = render_gif(log.steps, gif_path, log.reaches, env.params.upper_arm_length,
                              env.params.endpoint_from_elbow, every=every, dpi=dpi, title=title)
    return ReplayResult(mcap_path, gif_path, reaches, table, n_frames, settings)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    from armrepro.controllers.named_run import run_from_args, run_parser

    ap = run_parser("python -m armrepro.controllers.replay", __doc__.split("\n\n")[0], argv)
    r = ap.add_argument_group("the replay")
    r.add_argument("--reaches", type=int, default=DEFAULT_REACHES, help="number of reaches, >= 1")
    r.add_argument("--radius", type=float, default=None,
                   help="target radius in metres (default: the run's env.target_radius); the paper's "
                        "smaller targets are params.yaml shrink_target.radii")
    r.add_argument("--replay-strength", type=float, default=None, metavar="S",
                   help="muscle strength factor of the replay (default: the run's; paper: 1.0, 0.5)")
    r.add_argument("--replay-seed", type=int, default=None, metavar="K",
                   help="seed of the start posture and targets (default: the run's evaluation seed)")
    r.add_argument("--out", type=Path, default=None,
                   help="output directory (default: outputs/replays/<the run's path under outputs/runs>)")
    r.add_argument("--every", type=int, default=2, help="GIF: one frame every N control steps")
    r.add_argument("--dpi", type=int, default=100, help="GIF resolution (100: 640x360 px)")
    r.add_argument("--no-gif", action="store_true", help="write the MCAP only")
    r.add_argument("--onnx", type=Path, default=None,
                   help="run the exported actor (python -m armrepro.controllers.export) under onnxruntime instead")
    r.add_argument("--force", action="store_true",
                   help="replace an existing replay.mcap / replay.gif (never written through a symlink)")
    args = ap.parse_args(argv)
    if args.reaches < 1:
        ap.error(f"--reaches must be at least 1, got {args.reaches}")
    if args.radius is not None and not (math.isfinite(args.radius) and args.radius > 0):
        ap.error(f"--radius must be a positive length in metres, got {args.radius}")
    if args.replay_strength is not None and not (math.isfinite(args.replay_strength) and args.replay_strength > 0):
        ap.error(f"--replay-strength must be > 0, got {args.replay_strength}")
    if args.replay_seed is not None and args.replay_seed < 0:
        ap.error(f"--replay-seed must be >= 0, got {args.replay_seed}")
    if args.every < 1:
        ap.error(f"--every must be >= 1, got {args.every}")
    if args.dpi < 10:
        ap.error(f"--dpi must be >= 10, got {args.dpi}")
    if args.run_dir is not None and (args.strength is not None or args.seed is not None):
        ap.error("--strength and --seed name a run by its fields (with --algo and --her); the replay's own "
                 "muscle strength and seed are --replay-strength and --replay-seed")
    from armrepro.controllers.output_guard import OutputRefused

    try:
        run_dir = run_from_args(args)
        res = replay(run_dir, args.reaches, args.radius, args.replay_strength, args.out, args.replay_seed,
                     args.every, args.dpi, gif=not args.no_gif, onnx_path=args.onnx, force=args.force)
    except OutputRefused as err:  # the outputs are in the way: refused, exit status 1
        ap.exit(1, f"{ap.prog}: error: {err}\n")
    except (OSError, ValueError, TypeError) as err:  # a bad input or run: one line, exit status 1
        from armrepro.cli.overrides import fail

        fail(ap.prog, err)
    s = res.settings
    print(f"Replay of {s['run']} ({s['condition']}, trained at strength {s['trained_strength']:g}): "
          f"{s['n_reaches']} reaches, target radius {100 * s['target_radius']:g} cm, strength "
          f"{s['strength']:g}, seed {s['seed']}, controller {s['controller']}")
    print(format_table(res.table))
    ok = res.reaches["success"]
    ttt = res.reaches.loc[ok, "time_to_target"]
    med = f", time to target median {ttt.median():.2f} s" if len(ttt) else ""
    print(f"\nsuccess {ok.mean():.2f} ({int(ok.sum())}/{len(ok)}){med}")
    print(f"wrote {res.mcap_path}" + (f" and {res.gif_path} ({res.n_frames} frames)" if res.gif_path else ""))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
