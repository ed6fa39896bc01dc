"""The reach GIF: bars of the first frame, the title's labels, full muscle names, the target's colour (Fig 5's)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image, ImageColor

from armrepro.arm.params import MUSCLE_NAMES
from armrepro.controllers import animation
from armrepro.controllers.animation import ACT_COLOR, EXC_COLOR, MUSCLE_LABELS, bar_values, render_gif, replay_title
from armrepro.report import figures
from armrepro.report.colors import TARGET_COLOR, TARGET_EDGE_COLOR

EXC0 = np.array([0.9, 0.1, 0.5, 0.3, 0.7, 0.2])  # the first command of the reach
ACT0 = np.array([0.2, 0.6, 0.0, 0.8, 0.4, 0.5])  # activations at t = 0 (carried over from a previous reach)


def _steps(n: int = 4, reaches: int = 1) -> pd.DataFrame:
    rows = []
    for r in range(reaches):
        for k in range(n):
            row = {"reach": r, "t": 0.02 * k, "q1": 0.8, "q2": 1.2, "hand_x": 0.2, "hand_y": 0.4,
                   "target_x": 0.25, "target_y": 0.5, "radius": 0.075, "in_target": False}
            exc = np.zeros(6) if k == 0 else EXC0 * (1 - 0.1 * (k - 1))  # row 0 is logged with excitation 0
            act = ACT0 + 0.01 * k
            row.update({f"exc_{m}": v for m, v in zip(MUSCLE_NAMES, exc)})
            row.update({f"act_{m}": v for m, v in zip(MUSCLE_NAMES, act)})
            rows.append(row)
    return pd.DataFrame(rows)


def test_bars_show_the_command_issued_at_each_instant() -> None:
    steps = _steps(4, reaches=2)
    exc, act = bar_values(steps)
    np.testing.assert_allclose(exc[0], EXC0)  # t = 0: the first command, not the logged 0
    np.testing.assert_allclose(act[0], ACT0)  # the activations at t = 0
    np.testing.assert_allclose(exc[3], steps.loc[3, [f"exc_{m}" for m in MUSCLE_NAMES]].to_numpy(float))  # last row
    np.testing.assert_allclose(exc[4], EXC0)  # the next reach starts with its own first command


def _bar_widths(frame: Image.Image, color: str) -> list[int]:
    """Number of pixels near ``color`` in each band of rows holding it, top to bottom."""
    h = frame.height  # the bar axes: x from 0.82, y from 0.10 to 0.82 of the figure (the legend above is left out)
    a = np.asarray(frame.convert("RGB")).astype(int)[int(0.18 * h):int(0.90 * h), int(0.80 * frame.width):]
    near = np.abs(a - np.array(ImageColor.getrgb(color))).sum(axis=2) < 40
    counts = near.sum(axis=1)
    widths, band = [], []
    for c in counts:
        if c > 0:
            band.append(c)
        elif band:
            widths.append(max(band))
            band = []
    if band:
        widths.append(max(band))
    return widths


def test_first_frame_bars_equal_the_first_steps_values(tmp_path: Path) -> None:
    gif = tmp_path / "r.gif"
    render_gif(_steps(), gif, every=1)
    with Image.open(gif) as im:
        im.seek(0)
        frame = im.convert("RGB")
    px_per_unit = 0.16 * frame.width  # the bar axes' width spans 0 .. 1
    dark = _bar_widths(frame, ACT_COLOR)
    assert len(dark) == 6 - int((ACT0 == 0).sum())  # a zero activation draws no bar
    np.testing.assert_allclose(dark, ACT0[ACT0 > 0] * px_per_unit, atol=3)
    light = _bar_widths(frame, EXC_COLOR)  # the light bar around the dark one: its width where it is alone
    assert len(light) >= 6
    assert max(light) == pytest.approx(EXC0.max() * px_per_unit, abs=3)


def test_title_labels_both_seeds() -> None:
    t = replay_title("TD3-HER", 1.0, 3, 0.5, 0.075, 2873456)
    assert "training seed 3" in t and "target sequence seed 2873456" in t
    assert "trained at strength 1" in t and "replayed at strength 0.5" in t and "radius 7.5 cm" in t


@pytest.mark.parametrize("dpi", [60, 100])
def test_the_replay_title_fits_the_frame(dpi: int) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from armrepro.controllers.animation import fit_suptitle

    title = replay_title("TD3-HER", 1.0, 3, 0.5, 0.075, 2873456)
    fig = Figure(figsize=(6.4, 3.6), dpi=dpi)  # render_gif's frame
    FigureCanvasAgg(fig)
    text = fit_suptitle(fig, title)
    box = text.get_window_extent(fig.canvas.get_renderer())
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height
    assert text.get_fontsize() < 8  # the paper's longest title needed shrinking
    short = fit_suptitle(Figure(figsize=(6.4, 3.6), dpi=dpi), "TD3-HER")
    assert short.get_fontsize() == 8


def test_muscles_are_labelled_by_full_name() -> None:
    assert [label.replace("\n", " ") for label in MUSCLE_LABELS] == [m.replace("_", " ") for m in MUSCLE_NAMES]


def test_target_colour_is_fig5s(tmp_path: Path) -> None:
    import inspect

    assert animation.TARGET_COLOR is TARGET_COLOR and figures.TARGET_COLOR is TARGET_COLOR
    assert figures.TARGET_EDGE_COLOR is TARGET_EDGE_COLOR
    assert "#2ca02c" not in inspect.getsource(figures)  # the literal lives in one place
    gif = tmp_path / "r.gif"
    render_gif(_steps(), gif, every=1)
    with Image.open(gif) as im:
        im.seek(0)
        a = np.asarray(im.convert("RGB")).astype(int)[:, : int(0.72 * im.width)]
    # the target disc: Fig 5's green at alpha 0.35 over white; no red anywhere
    fill = np.array(ImageColor.getrgb(TARGET_COLOR)) * animation.TARGET_ALPHA + 255 * (1 - animation.TARGET_ALPHA)
    assert (np.abs(a - fill).sum(axis=2) < 30).sum() > 200
    red = (a[..., 0] > 180) & (a[..., 1] < 140) & (a[..., 2] < 140)
    assert not red.any()
