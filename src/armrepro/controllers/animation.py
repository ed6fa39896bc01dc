"""Animated GIF of logged reaches, the arm seen from above (matplotlib + Pillow, no ffmpeg).

    python -m armrepro.controllers.animation LOG.mcap [--out reaches.gif] [--every 2] [--dpi 100]

Works on any reach log of :mod:`armrepro.logs` (``final_eval.mcap``, ``replay.mcap``).
Frame: the right arm in the horizontal plane, shoulder at the origin, +x lateral, +y straight ahead
(docs/model.md, "Frame, state and control"); the body (ellipse, head circle) lies medial to the shoulder. Drawn: the
target circle of the reach's radius (the colour of the report's Fig 5, darker while the hand is
inside), upper arm and forearm, the hand path of the current reach so far, and bars of the six
muscles (full names): the excitation the controller commands at that instant (light; it acts over
the next control step) and the activation (dark). One frame every ``every`` control steps of each reach (its first and last step always
included), shown in real time; the last frame of each reach stays 0.4 s.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from PIL import Image, ImageColor

from armrepro.arm.kinematics import arm_points
from armrepro.arm.params import MUSCLE_NAMES, ArmParams
from armrepro.report.colors import TARGET_COLOR, TARGET_EDGE_COLOR

_ARM = ArmParams()

#: Torso seen from above [m]: centre, full width (x) and depth (y); head centre and radius [m].
BODY_CENTER = (-0.20, -0.03)
BODY_SIZE = (0.44, 0.24)
HEAD_CENTER = (-0.20, -0.01)
HEAD_RADIUS = 0.085
#: Plot window [m].
XLIM = (-0.62, 0.72)
YLIM = (-0.22, 0.72)
CONTROL_PERIOD = 0.02  # s, default spacing of logged steps
REACH_END_PAUSE_MS = 400  # the last frame of each reach stays this long [ms]
TARGET_ALPHA, TARGET_ALPHA_INSIDE = 0.35, 0.7  # Fig 5's alpha; darker while the hand is in the target
MISSED_COLOR = "#aa3333"  # the "missed" label
EXC_COLOR, ACT_COLOR = "#9fc5e8", "#0b5394"
_COLORS = ("#000000", "#333333", "#8a8176", "#d9d4cc", "#e8e2d8", TARGET_COLOR, TARGET_EDGE_COLOR, MISSED_COLOR,
           "#3d85c6", "#f1c232", EXC_COLOR, ACT_COLOR)
#: Bar labels: the muscles' full names, two lines where long.
MUSCLE_LABELS = tuple(n.replace("_", " ").replace(" ", "\n", 1) if len(n) > 10 else n for n in MUSCLE_NAMES)

__all__ = ["MUSCLE_LABELS", "bar_values", "fit_suptitle", "frame_rows", "main", "render_gif", "replay_title"]


def bar_values(steps: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(excitation, activation) drawn at each row of ``steps``: the command issued there, the state there.

    A logged row holds the excitation that *led* to it (0 at a reach's t = 0, when no command of
    the reach has acted yet); the bars show the command issued at the row's instant instead, i.e.
    the next row's excitation within the same reach (the last row keeps its own).
    """
    exc = steps[[f"exc_{m}" for m in MUSCLE_NAMES]].to_numpy(float)
    act = steps[[f"act_{m}" for m in MUSCLE_NAMES]].to_numpy(float)
    reach = steps["reach"].to_numpy()
    shown = exc.copy()
    same = np.r_[reach[1:] == reach[:-1], False]  # the next row belongs to the same reach
    shown[same] = exc[np.flatnonzero(same) + 1]
    return shown, act


def replay_title(condition: str, trained_strength: float, training_seed: int, strength: float,
                 radius_m: float, target_seed: int) -> str:
    """GIF title of a replay: which controller (condition, strength, training seed) and which reaches (seed of the targets)."""
    return (f"{condition}, training seed {training_seed}, trained at strength {trained_strength:g}  |  "
            f"replayed at strength {strength:g}, radius {100 * radius_m:g} cm, target sequence seed {target_seed}")


def fit_suptitle(fig: Any, title: str, fontsize: float = 8.0, min_fontsize: float = 5.0, margin: float = 0.98) -> Any:
    """The figure's title, its font shrunk (down to ``min_fontsize``, then on two lines) to fit the width."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    text = fig.suptitle(title, fontsize=fontsize, y=0.995)
    canvas = fig.canvas if hasattr(fig.canvas, "get_renderer") else FigureCanvasAgg(fig)
    renderer = canvas.get_renderer()
    room = margin * fig.bbox.width
    width = text.get_window_extent(renderer).width
    if width > room:
        text.set_fontsize(max(min_fontsize, fontsize * room / width))
        if text.get_window_extent(renderer).width > room and "  |  " in title:
            text.set_text(title.replace("  |  ", "\n", 1))
    return text


def frame_rows(steps: pd.DataFrame, every: int = 2) -> np.ndarray:
    """Row positions of ``steps`` drawn as frames: every ``every``-th step of each reach, plus its last."""
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    rows: list[int] = []
    reach = steps["reach"].to_numpy()
    starts = np.flatnonzero(np.r_[True, reach[1:] != reach[:-1]])
    ends = np.r_[starts[1:], len(reach)]
    for a, b in zip(starts, ends):
        pick = list(range(a, b, every))
        if pick[-1] != b - 1:
            pick.append(b - 1)
        rows += pick
    return np.asarray(rows, dtype=np.int64)


def render_gif(
    steps: pd.DataFrame,
    path: str | Path,
    reaches: pd.DataFrame | None = None,
    upper_arm_length: float = _ARM.upper_arm_length,
    forearm_length: float = _ARM.endpoint_from_elbow,
    every: int = 2,
    dpi: int = 100,
    title: str = "",
) -> int:
    """Write the animated GIF of logged ``steps`` (``ReachLog.steps``) to ``path``; returns the frame count.

    ``reaches`` (``ReachLog.reaches``), if given, adds each reach's outcome once it is known
    (success: from the time to target on; failure: at its last frame). Lengths in m.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Ellipse

    if len(steps) == 0:
        raise ValueError("no steps to animate")
    rows = frame_rows(steps, every)
    t_all = steps["t"].to_numpy(dtype=float)
    gaps = np.diff(t_all)
    gaps = gaps[gaps > 0]  # steps within a reach (t restarts at 0 with every reach)
    dt = float(np.median(gaps)) if gaps.size else CONTROL_PERIOD
    outcome: dict[int, tuple[bool, float]] = {}
    if reaches is not None:
        for r in reaches.itertuples(index=False):
            outcome[int(r.reach)] = (bool(r.success), float(r.time_to_target))
    n_reaches = int(steps["reach"].nunique())
    reach_ids = {int(r): k for k, r in enumerate(pd.unique(steps["reach"]))}

    q1, q2 = steps["q1"].to_numpy(float), steps["q2"].to_numpy(float)
    hx, hy = steps["hand_x"].to_numpy(float), steps["hand_y"].to_numpy(float)
    exc, act = bar_values(steps)
    tx, ty = steps["target_x"].to_numpy(float), steps["target_y"].to_numpy(float)
    rad = steps["radius"].to_numpy(float)
    inside = steps["in_target"].to_numpy(bool)
    reach_col = steps["reach"].to_numpy()
    first_row = {int(r): int(np.flatnonzero(reach_col == r)[0]) for r in reach_ids}
    last_row = {int(r): int(np.flatnonzero(reach_col == r)[-1]) for r in reach_ids}

    fig = Figure(figsize=(6.4, 3.6), dpi=dpi)
    FigureCanvasAgg(fig)  # off-screen, no pyplot state
    ax = fig.add_axes((0.01, 0.02, 0.70, 0.91))
    bx = fig.add_axes((0.82, 0.10, 0.16, 0.72))
    ax.set_xlim(*XLIM)
    ax.set_ylim(*YLIM)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.add_patch(Ellipse(BODY_CENTER, *BODY_SIZE, facecolor="#d9d4cc", edgecolor="#8a8176", lw=1.0, zorder=1))
    ax.add_patch(Circle(HEAD_CENTER, HEAD_RADIUS, facecolor="#e8e2d8", edgecolor="#8a8176", lw=1.0, zorder=2))
    ax.plot([HEAD_CENTER[0]], [HEAD_CENTER[1] + HEAD_RADIUS], marker="^", color="#8a8176", ms=5, zorder=2)
    ax.plot([XLIM[0] + 0.04, XLIM[0] + 0.14], [YLIM[0] + 0.04] * 2, color="k", lw=2)
    ax.text(XLIM[0] + 0.09, YLIM[0] + 0.055, "10 cm", ha="center", va="bottom", fontsize=7)
    target = Circle((0.0, 0.0), 0.01, facecolor=TARGET_COLOR, edgecolor=TARGET_EDGE_COLOR, alpha=TARGET_ALPHA,
                    lw=1.0, zorder=3)
    ax.add_patch(target)
    (path_line,) = ax.plot([], [], color="#3d85c6", lw=1.2, alpha=0.9, zorder=4)
    (arm_line,) = ax.plot([], [], color="#333333", lw=5, solid_capstyle="round", zorder=5)
    (joints,) = ax.plot([], [], "o", color="#f1c232", mec="#333333", ms=6, zorder=6)
    header = ax.text(0.01, 0.99, "", transform=ax.transAxes, ha="left", va="top", fontsize=9,
                     family="monospace")
    status = ax.text(0.99, 0.99, "", transform=ax.transAxes, ha="right", va="top", fontsize=9, weight="bold")
    if title:
        fit_suptitle(fig, title)

    y = np.arange(len(MUSCLE_NAMES))
    exc_bars = bx.barh(y, np.zeros(len(y)), height=0.8, color=EXC_COLOR, label="excitation")
    act_bars = bx.barh(y, np.zeros(len(y)), height=0.4, color=ACT_COLOR, label="activation")
    bx.set_xlim(0, 1)
    bx.set_yticks(y, MUSCLE_LABELS, fontsize=6.5)
    bx.invert_yaxis()
    bx.set_xticks([0, 0.5, 1])
    bx.tick_params(axis="x", labelsize=7)
    bx.legend(loc="upper center", bbox_to_anchor=(0.5, 1.16), fontsize=7, frameon=False, ncol=1)

    l1, l2 = float(upper_arm_length), float(forearm_length)
    dynamic = [target, path_line, arm_line, joints, header, status, *exc_bars, *act_bars]
    for artist in dynamic:
        artist.set_animated(True)  # left out of the cached background, drawn per frame (blitting)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    frame_ms = round(1000 * every * dt)
    frames: list[Image.Image] = []
    durations: list[int] = []
    palette: Image.Image | None = None
    for i in rows:
        reach = int(reach_col[i])
        ex, ey, px, py = arm_points(l1, l2, q1[i], q2[i])
        arm_line.set_data([0.0, ex, px], [0.0, ey, py])
        joints.set_data([0.0, ex, px], [0.0, ey, py])
        a = first_row[reach]
        path_line.set_data(hx[a:i + 1], hy[a:i + 1])
        target.center = (float(tx[i]), float(ty[i]))
        target.set_radius(float(rad[i]) if math.isfinite(rad[i]) else 0.0)
        target.set_alpha(TARGET_ALPHA_INSIDE if inside[i] else TARGET_ALPHA)
        header.set_text(f"reach {reach_ids[reach] + 1}/{n_reaches}  t = {t_all[i]:4.2f} s")
        text, color = "", "k"
        if reach in outcome:
            ok, ttt = outcome[reach]
            if ok and t_all[i] >= ttt - 1e-9:
                text, color = f"success, {ttt:.2f} s", TARGET_EDGE_COLOR
            elif not ok and i == last_row[reach]:
                text, color = "missed", MISSED_COLOR
        status.set_text(text)
        status.set_color(color)
        for bar, v in zip(exc_bars, exc[i]):
            bar.set_width(v if math.isfinite(v) else 0.0)
        for bar, v in zip(act_bars, act[i]):
            bar.set_width(v if math.isfinite(v) else 0.0)
        fig.canvas.restore_region(background)
        for artist in dynamic:
            fig.draw_artist(artist)
        rgb = Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
        if palette is None:
            palette = _palette(rgb)
        frames.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
        durations.append(REACH_END_PAUSE_MS if i == last_row[reach] else frame_ms)
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=durations, loop=0,
                   optimize=False)
    os.replace(tmp, path)
    return len(frames)


def _palette(first: Image.Image) -> Image.Image:
    """One palette for every frame: the first frame plus swatches of the drawing colours and their blends."""
    colors = [ImageColor.getrgb(c) for c in _COLORS]
    swatch = []
    for c in colors:  # the colours over white and over each other, as antialiasing and alpha produce
        for d in colors + [(255, 255, 255)]:
            for w in (0.0, 0.25, 0.45, 0.6, 0.8):
                swatch.append(tuple(round(w * x + (1 - w) * y) for x, y in zip(c, d)))
    strip = Image.new("RGB", (len(swatch), 8))
    strip.putdata([p for _ in range(8) for p in swatch])
    both = Image.new("RGB", (first.width + strip.width, max(first.height, strip.height)), "white")
    both.paste(first, (0, 0))
    both.paste(strip, (first.width, 0))
    return both.quantize(colors=160, method=Image.Quantize.MEDIANCUT)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    from armrepro.logs import FORMAT_METADATA, CorruptLogError, read_reach_log

    ap = argparse.ArgumentParser(prog="python -m armrepro.controllers.animation",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("log", type=Path, help="a reach log (.mcap) written by armrepro")
    ap.add_argument("--out", type=Path, default=None,
                    help="GIF to write (default: LOG with .gif); missing directories are created")
    ap.add_argument("--every", type=int, default=2, help="draw every N-th control step (default 2)")
    ap.add_argument("--dpi", type=int, default=100, help="resolution (default 100: 640x360 px)")
    args = ap.parse_args(argv)
    if args.every < 1:
        ap.error("--every must be >= 1")
    if args.dpi < 10:
        ap.error("--dpi must be >= 10")
    if not args.log.is_file():
        ap.error(f"{args.log}: no such file")
    out = args.out or args.log.with_suffix(".gif")
    if out.is_dir():
        ap.error(f"--out {out}: is a directory; give the GIF's file name")
    try:
        log = read_reach_log(args.log)
    except CorruptLogError as exc:  # nothing usable in the log: one line, no traceback
        raise SystemExit(f"error: {exc}") from None
    meta = log.metadata.get(FORMAT_METADATA, {})
    if len(log.steps) == 0:
        raise SystemExit(f"error: {args.log}: the log holds no steps to animate")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)  # --out missing_dir/x.gif creates missing_dir
    except OSError as exc:  # a parent is a file, or not writable
        ap.error(f"--out {out}: cannot create its directory ({exc.strerror})")
    n = render_gif(log.steps, out, log.reaches, float(meta.get("upper_arm_length", _ARM.upper_arm_length)),
                   float(meta.get("forearm_length", _ARM.endpoint_from_elbow)), args.every, args.dpi,
                   title=args.log.name)
    print(f"wrote {out} ({n} frames, {out.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
