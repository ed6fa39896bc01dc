"""A demonstration of the arm model and the reach task without training: a fixed controller reaching.

``python -m armrepro.demo [--reaches 8] [--seed 0] [--strength 1.0] [--controller joint|random] [--out DIR]``

``joint`` (default): :class:`armrepro.demo.joint_controller.JointSpaceController`, a fixed proportional-
derivative drive in joint space split onto the six muscles; it acquires the targets, so the
table and the GIF show the Hill-type arm reaching (speed, overshoot, holding in the target).
``random``: excitations drawn uniformly in [0, --level] every 20 ms, what the learning
algorithms start from (it rarely reaches a target and often parks the arm on a joint stop).

Each reach starts where the previous one ended (as in training). Writes ``demo.mcap`` (every
step, :mod:`armrepro.logs`) and ``demo.gif`` (:mod:`armrepro.controllers.animation`) into ``--out``
(default ``outputs/demo``) and prints one row per reach.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from armrepro.arm.params import DEFAULT_STRENGTH
from armrepro.demo.joint_controller import JointSpaceController
from armrepro.task import ArmReachEnv

CONTROLLERS = ("joint", "random")
MCAP_FILE, GIF_FILE = "demo.mcap", "demo.gif"


@dataclass
class DemoResult:
    """What the demo ran and wrote: one row per reach, the log and (if drawn) the GIF."""

    reaches: pd.DataFrame
    table: pd.DataFrame
    mcap: Path
    gif: Path | None
    n_frames: int


def make_policy(controller: str, env: ArmReachEnv, seed: int, level: float = 0.5) -> Any:
    """The demo's ``policy(obs)``: ``joint`` (the fixed reach controller) or ``random`` (uniform in [0, level])."""
    if controller == "joint":
        return JointSpaceController(env)
    if controller == "random":
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(0.0, level, 6)
    raise ValueError(f"unknown controller {controller!r}; choose one of {', '.join(CONTROLLERS)}")


def run_demo(n_reaches: int, seed: int, strength: float, controller: str = "joint", level: float = 0.5,
             out: str | Path = "outputs/demo", gif: bool = True) -> DemoResult:
    """Run ``n_reaches`` reaches with ``controller`` at muscle ``strength``; log them (and draw the GIF) into ``out``."""
    from armrepro.controllers.animation import render_gif
    from armrepro.controllers.replay import reach_table
    from armrepro.logs import ReachLogWriter, read_reach_log
    from armrepro.runs.evaluation import run_reaches

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = ArmReachEnv(strength=strength)
    policy = make_policy(controller, env, seed, level)
    meta = {"armrepro.demo": {"controller": controller, "seed": str(seed), "strength": str(strength),
                              "level": str(level) if controller == "random" else ""}}
    mcap = out / MCAP_FILE
    with ReachLogWriter(mcap, metadata=meta, upper_arm_length=env.params.upper_arm_length,
                        forearm_length=env.params.endpoint_from_elbow) as writer:
        reaches = run_reaches(policy, env, n_reaches, seed, log=writer)
    log = read_reach_log(mcap)
    gif_path, n_frames = None, 0
    if gif:
        gif_path = out / GIF_FILE
        n_frames = render_gif(log.steps, gif_path, log.reaches, env.params.upper_arm_length,
                              env.params.endpoint_from_elbow,
                              title=f"demo: {describe(controller, level)}, strength {strength:g}, seed {seed}")
    return DemoResult(reaches, reach_table(reaches, log.steps), mcap, gif_path, n_frames)


def describe(controller: str, level: float = 0.5) -> str:
    """One phrase naming the controller."""
    if controller == "joint":
        return "fixed joint-space reach controller (untrained)"
    return f"random excitations in [0, {level:g}]"


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    from armrepro.controllers.replay import format_table

    ap = argparse.ArgumentParser(prog="python -m armrepro.demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--reaches", type=int, default=8, help="number of reaches (default 8)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the start posture and the targets (default 0)")
    ap.add_argument("--strength", type=float, default=DEFAULT_STRENGTH, help="muscle strength factor (paper: 1.0, 0.5)")
    ap.add_argument("--controller", choices=CONTROLLERS, default="joint",
                    help="joint: the fixed reach controller (default); random: random excitations")
    ap.add_argument("--level", type=float, default=0.5, help="maximum random excitation in [0, 1] (--controller random)")
    ap.add_argument("--out", type=Path, default=Path("outputs/demo"), help="directory for demo.mcap and demo.gif")
    ap.add_argument("--no-gif", action="store_true", help="skip the GIF (faster)")
    args = ap.parse_args(argv)
    if args.reaches < 1:
        ap.error("--reaches must be at least 1")
    if args.seed < 0:
        ap.error("--seed must be >= 0")
    if not 0.0 < args.strength <= 1.0:
        ap.error("--strength must lie in (0, 1]")
    if not 0.0 <= args.level <= 1.0:
        ap.error("--level must lie in [0, 1]")
    if args.out.exists() and not args.out.is_dir():
        ap.error(f"--out {args.out}: is a file; give a directory")
    res = run_demo(args.reaches, args.seed, args.strength, args.controller, args.level, args.out, not args.no_gif)
    env = ArmReachEnv()
    print(f"{args.reaches} reaches of the 2-joint 6-muscle arm, {describe(args.controller, args.level)}, "
          f"strength {args.strength:g}; target radius {100 * env.target_radius:g} cm, timeout {env.timeout:g} s; "
          f"each reach starts where the last ended")
    print(format_table(res.table))
    ok = res.reaches["success"]
    print(f"\nsuccess {ok.mean():.2f} ({int(ok.sum())}/{len(ok)})")
    print(f"wrote {res.mcap} (every step: joint angles, excitations, activations, hand, target)")
    if res.gif is not None:
        print(f"wrote {res.gif} ({res.n_frames} frames; the arm from above, muscle bars)")


if __name__ == "__main__":
    main()
