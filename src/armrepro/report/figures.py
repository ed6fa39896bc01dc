"""The report's figures (PNG), drawn from precomputed bands and tables; deterministic bytes.

Colours follow the paper where it says them (no-HER curves blue and green, DDPG without HER green;
HER curves red and orange); which HER algorithm is orange is our choice. Every paper value drawn
is labelled "paper" with its source.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Sequence
from typing import Any, Callable, TypeVar

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np

from armrepro.algorithms import condition_colors  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import Circle, Ellipse  # noqa: E402

from armrepro.arm import MUSCLE_NAMES, ArmParams  # noqa: E402
from armrepro.report import paper  # noqa: E402
from armrepro.report.colors import TARGET_COLOR, TARGET_EDGE_COLOR  # noqa: E402
from armrepro.report.conditions import StudyConditions  # noqa: E402

DPI = 110
COLORS: dict[str, str] = condition_colors()  # the algorithm registry's colours (the paper's)
PAPER_COLOR = "0.35"
STYLE: dict[str, object] = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 7.5,
                            "figure.facecolor": "white", "axes.grid": True, "grid.alpha": 0.3}
#: Torso drawn in Fig 5 (drawing only): Winter's biacromial breadth 0.259 x height, chest depth
#: ~0.14 x height [chosen]; the right shoulder (origin) sits on the ellipse's right edge.
BODY_HALF_WIDTH_PER_HEIGHT = 0.259 / 2
BODY_DEPTH_PER_HEIGHT = 0.14
F = TypeVar("F", bound=Callable[..., Any])
UPPER_ARM_COLOR = "#1f77b4"
FOREARM_COLOR = "#ff7f0e"


def color(condition: str) -> str:
    """A condition's figure colour from the algorithm registry (read now), 'C0' for a label it does not know."""
    return condition_colors().get(condition, "C0")


def fig_name(number: int | None, what: str, strength: float, supplementary: bool = False) -> str:
    """'Fig 3 (reproduced)' for a figure of the paper, else what it shows at that strength (no figure of the paper)."""
    if number is None:
        return f"{what}, {100 * strength:g} % muscle force (no figure of the paper)"
    return f"{'Supplementary ' if supplementary else ''}Fig {number} (reproduced)"


def save(fig: plt.Figure, path: Path, dpi: int = DPI) -> Path:
    """Write a figure as PNG at ``dpi`` without version metadata (identical bytes for identical input)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return path


def styled(fn: F) -> F:
    """Run a figure function under matplotlib's default style plus :data:`STYLE` (ignores user rc)."""
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with plt.style.context("default"), plt.rc_context(STYLE):
            return fn(*args, **kwargs)
    return wrapper  # type: ignore[return-value]


def _figure(ncols: int, nrows: int = 1,
            size: tuple[float, float] = (10.0, 4.0)) -> tuple[plt.Figure, np.ndarray]:
    fig, axes = plt.subplots(nrows, ncols, figsize=size, squeeze=False)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    return fig, axes


def _no_data(ax: plt.Axes, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9, wrap=True,
            color="0.3")


def _legend_below(fig: plt.Figure, axes: list[plt.Axes], bottom: float = 0.15) -> None:
    """One legend for all panels under the figure (labels deduplicated, first occurrence kept)."""
    handles: dict[str, object] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.tight_layout(rect=(0.0, bottom, 1.0, 1.0))
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=3, framealpha=0.9,
                   bbox_to_anchor=(0.5, 0.005))


def _band(ax: plt.Axes, b: pd.DataFrame, x: str, color: str, label: str, scale: float = 1.0) -> bool:
    b = b.sort_values(x)
    if b.empty or not np.isfinite(b["median"].to_numpy(float)).any():
        return False
    xs = b[x].to_numpy(float) * scale
    ax.fill_between(xs, b["q25"].to_numpy(float), b["q75"].to_numpy(float), color=color, alpha=0.2, lw=0)
    ax.plot(xs, b["median"].to_numpy(float), color=color, lw=2, label=label, marker="o", ms=3)
    return True


def _cell(b: pd.DataFrame, condition: str, strength: float) -> pd.DataFrame:
    return b[(b["condition"] == condition) & np.isclose(b["strength"].astype(float), strength)]


@styled
def learning_curves(success: pd.DataFrame, ttt: pd.DataFrame, strength: float, path: Path,
                    number: int | None, conds: StudyConditions, dpi: int = DPI) -> Path:
    """Figs 3/4: (A) fraction success and (B) time to target vs simulated minutes, median + IQR band, per
    condition of ``conds`` (``number``: the paper's figure, None if it has none for this strength)."""
    fig, axes = _figure(2, size=(11.0, 5.6))
    a, b = axes[0]
    drawn = False
    for c in conds.labels:
        n = int(_cell(success, c, strength)["n"].max()) if len(_cell(success, c, strength)) else 0
        drawn |= _band(a, _cell(success, c, strength), "sim_minutes", color(c), f"{c} (n={n})")
        _band(b, _cell(ttt, c, strength), "sim_minutes", color(c), f"_{c}")
    if not drawn:
        _no_data(a, "no learning-curve data for this strength (n/a)")
        _no_data(b, "no learning-curve data for this strength (n/a)")
    her, no_her = paper.FINAL_SUCCESS_HER, paper.FINAL_SUCCESS_NO_HER
    for pv in (her, no_her):
        a.axhline(pv.number, color=PAPER_COLOR, ls="--", lw=0.9)
    a.plot([], [], color=PAPER_COLOR, ls="--", lw=0.9,
           label=f"paper: final {her.text('{:.1f}')} with HER, {no_her.text('{:.1f}')} without "
                 f"({her.source}, text)")
    for c in conds.her:
        pv = paper.plateau(c, strength, True)
        if pv is None:  # a condition or strength the paper does not have
            continue
        a.axvline(pv.number, color=color(c), ls=":", lw=1.3,
                  label=f"paper: {c} plateau {pv.text()} ({pv.source.split(',')[0]}, text)")
    ttt = paper.FINAL_TIME_TO_TARGET_S
    b.axhline(ttt.number, color=PAPER_COLOR, ls="--", lw=0.9,
              label=f"paper: {ttt.text('{:.1f}')} at the end of training ({ttt.source.split(',')[0]}, text)")
    a.set(title="A  Fraction of reaches successful", xlabel="simulated training [min]",
          ylabel="fraction success", ylim=(-0.02, 1.05))
    b.set(title="B  Time to target (runs with ≥ 1 successful reach)", xlabel="simulated training [min]",
          ylabel="time to target [s]", ylim=(0.0, 1.0))
    fig.suptitle(f"{fig_name(number, 'Learning curves', strength)}: {100 * strength:g} % muscle force; lines = median "
                 "over runs, bands = 25th-75th percentile", fontsize=10)
    _legend_below(fig, [a, b])
    return save(fig, path, dpi)


@styled
def shrink_curves(success: pd.DataFrame, ttt: pd.DataFrame, strength: float, path: Path, number: int | None,
                  conds: StudyConditions, dpi: int = DPI) -> Path:
    """Figs 6/7: (A) fraction success and (B) time to target vs target radius [cm], median + IQR band, per
    condition of ``conds`` (``number``: the paper's figure, None if it has none for this strength)."""
    fig, axes = _figure(2, size=(11.0, 5.6))
    a, b = axes[0]
    drawn = False
    for c in conds.labels:
        n = int(_cell(success, c, strength)["n"].max()) if len(_cell(success, c, strength)) else 0
        drawn |= _band(a, _cell(success, c, strength), "radius", color(c), f"{c} (n={n})", scale=100.0)
        _band(b, _cell(ttt, c, strength), "radius", color(c), f"_{c}", scale=100.0)
    if not drawn:
        _no_data(a, "no shrink-target data for this strength (n/a)")
        _no_data(b, "no shrink-target data for this strength (n/a)")
    for ax in (a, b):
        ax.set_xticks(list(paper.TARGET_RADII_CM))
        ax.set_xticklabels([f"{r:g}" for r in paper.TARGET_RADII_CM], fontsize=8)
        ax.axvspan(0.0, paper.DIFFICULT_BELOW_CM.number, color="0.9", zorder=0)
    a.set(title="A  Fraction of reaches successful", xlabel="target radius [cm]", ylabel="fraction success",
          ylim=(-0.02, 1.05), xlim=(0.0, 8.0))
    b.set(title="B  Time to target (runs with ≥ 1 successful reach)", xlabel="target radius [cm]",
          ylabel="time to target [s]", ylim=(0.0, 1.0), xlim=(0.0, 8.0))
    hard = paper.DIFFICULT_BELOW_CM
    a.plot([], [], color="0.85", lw=6, label=f"paper: below {hard.text()} 'difficult' ({hard.source})")
    fig.suptitle(f"{fig_name(number, 'Smaller targets', strength)}: smaller targets, {100 * strength:g} % muscle "
                 "force, no retraining; median over runs, 25th-75th percentile band", fontsize=10)
    _legend_below(fig, [a, b])
    return save(fig, path, dpi)


@dataclass
class ReachPanel:
    """One Fig 5 panel: the reach's arm geometry [m] and its title, or a message when absent."""

    role: str
    title: str
    elbow: np.ndarray | None = None
    hand: np.ndarray | None = None
    target: tuple[float, float] | None = None
    radius: float = math.nan
    message: str = ""


def _body(arm: ArmParams) -> Ellipse:
    hw = BODY_HALF_WIDTH_PER_HEIGHT * arm.height
    return Ellipse((-hw, 0.0), 2 * hw, BODY_DEPTH_PER_HEIGHT * arm.height, facecolor="#aec7e8",
                   edgecolor="#1f77b4", alpha=0.6, lw=1.0)


@styled
def example_reaches(panels: list[ReachPanel], path: Path, arm: ArmParams | None = None, dpi: int = DPI) -> Path:
    """Fig 5: reaches seen from above: body, target, upper arm and forearm, opacity rising with time."""
    arm = arm or ArmParams()
    fig, axes = _figure(len(panels), size=(4.2 * len(panels), 4.6))
    hw = BODY_HALF_WIDTH_PER_HEIGHT * arm.height
    xs, ys = [-2 * hw - 0.02, 0.1], [-BODY_DEPTH_PER_HEIGHT * arm.height / 2 - 0.02, 0.1]
    for p in panels:
        if p.hand is not None and p.elbow is not None:
            xs += [float(np.nanmin(p.hand[:, 0])), float(np.nanmax(p.hand[:, 0])),
                   float(np.nanmin(p.elbow[:, 0])), float(np.nanmax(p.elbow[:, 0]))]
            ys += [float(np.nanmin(p.hand[:, 1])), float(np.nanmax(p.hand[:, 1])),
                   float(np.nanmin(p.elbow[:, 1])), float(np.nanmax(p.elbow[:, 1]))]
        if p.target is not None and math.isfinite(p.radius):
            xs += [p.target[0] - p.radius, p.target[0] + p.radius]
            ys += [p.target[1] - p.radius, p.target[1] + p.radius]
    lo_x, hi_x, lo_y, hi_y = min(xs) - 0.05, max(xs) + 0.05, min(ys) - 0.05, max(ys) + 0.05
    span = max(hi_x - lo_x, hi_y - lo_y)
    cx, cy = (lo_x + hi_x) / 2, (lo_y + hi_y) / 2
    for ax, p, letter in zip(axes[0], panels, "ABCDEFG"):
        ax.set_aspect("equal")
        ax.set_xlim(cx - span / 2, cx + span / 2)
        ax.set_ylim(cy - span / 2, cy + span / 2)
        ax.set_title(f"{letter}  {p.title}", fontsize=8.5)
        ax.set_xlabel("x [m] (right)")
        ax.set_ylabel("y [m] (anterior)")
        ax.add_patch(_body(arm))
        if p.hand is None or p.elbow is None:
            _no_data(ax, p.message or "n/a")
            continue
        if p.target is not None and math.isfinite(p.radius):
            ax.add_patch(Circle(p.target, p.radius, facecolor=TARGET_COLOR, edgecolor=TARGET_EDGE_COLOR, alpha=0.35,
                                lw=1))
        n = len(p.hand)
        ax.plot(p.hand[:, 0], p.hand[:, 1], color="0.3", lw=0.8, ls=":")
        for k in range(n):
            alpha = 0.08 + 0.92 * (k / (n - 1) if n > 1 else 1.0)
            ax.plot([0.0, p.elbow[k, 0]], [0.0, p.elbow[k, 1]], color=UPPER_ARM_COLOR, lw=1.6, alpha=alpha,
                    solid_capstyle="round")
            ax.plot([p.elbow[k, 0], p.hand[k, 0]], [p.elbow[k, 1], p.hand[k, 1]], color=FOREARM_COLOR, lw=1.6,
                    alpha=alpha, solid_capstyle="round")
        ax.plot([0.0], [0.0], "ko", ms=3)
    fig.suptitle("Fig 5 (reproduced): example reaches from above; blue = upper arm, orange = forearm, "
                 "green = target; opacity increases with time", fontsize=9.5)
    fig.tight_layout()
    return save(fig, path, dpi)


@styled
def activation_histograms(hist: pd.DataFrame, extremes: pd.DataFrame, strength: float, path: Path,
                          number: int | None, her: Sequence[str], dpi: int = DPI) -> Path:
    """Suppl. Figs 1/2: distribution of commanded activations per muscle, one row per HER condition of ``her``."""
    conds = tuple(her) or ("no HER condition",)
    fig, axes = _figure(len(MUSCLE_NAMES), nrows=len(conds), size=(14.0, 2.5 * len(conds)))
    lo, hi = paper.EXTREME_LOW.number, paper.EXTREME_HIGH.number
    for i, c in enumerate(conds):
        part = _cell(hist, c, strength)
        for j, m in enumerate(MUSCLE_NAMES):
            ax = axes[i, j]
            ax.axvspan(0.0, lo, color="0.9", zorder=0)
            ax.axvspan(hi, 1.0, color="0.9", zorder=0)
            h = part[part["muscle"] == m].sort_values("bin_lo")
            if i == 0:
                ax.set_title(m.replace("_", " "), fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{c}\nfraction of steps")
            ax.set_xlim(0, 1)
            if h.empty or float(h["count"].sum()) == 0:
                _no_data(ax, "no controller\n> 90 % success")
                continue
            ax.bar(h["bin_lo"].to_numpy(float), h["fraction"].to_numpy(float),
                   width=(h["bin_hi"] - h["bin_lo"]).to_numpy(float), align="edge", color=color(c),
                   edgecolor="white", lw=0.4)
            e = _cell(extremes, c, strength)
            e = e[e["muscle"] == m]
            if len(e):
                ax.text(0.5, 0.95, f"<5 % or >95 %: {float(e['frac_extreme'].iloc[0]):.2f}",
                        transform=ax.transAxes, ha="center", va="top", fontsize=7)
            ax.set_ylim(0, 1)
            if i == len(conds) - 1:
                ax.set_xlabel("commanded activation")
    fig.suptitle(f"{fig_name(number, 'Activations', strength, supplementary=True)}: commanded activations of HER "
                 "controllers with "
                 f"> 90 % success, {100 * strength:g} % muscle force\ngrey = below 5 % / above 95 %; "
                 f"{paper.EXTREME_FRACTION.label('{:.2f}')} of commands there", fontsize=9.5)
    fig.tight_layout()
    return save(fig, path, dpi)


@styled
def coactivation_counts(nactive: pd.DataFrame, path: Path, her: Sequence[str], strengths: Sequence[float],
                        dpi: int = DPI) -> Path:
    """Suppl. Fig 3: fraction of time steps with n = 0..6 muscles active (> 10 %), one panel per strength of
    ``strengths``, one bar per HER condition of ``her``."""
    conds = tuple(her)
    fig, axes = _figure(max(1, len(strengths)), size=(5.5 * max(1, len(strengths)), 4.0))
    x = np.arange(len(MUSCLE_NAMES) + 1)
    width = 0.76 / max(1, len(conds))
    for ax, s, letter in zip(axes[0], strengths, "ABCDEFGH"):
        any_data = False
        for k, c in enumerate(conds):
            part = _cell(nactive, c, s).sort_values("n_active")
            if part.empty or float(part["count"].sum()) == 0:
                continue
            any_data = True
            frac = part.set_index("n_active")["fraction"].reindex(x, fill_value=0.0).to_numpy(float)
            ax.bar(x + (k - (len(conds) - 1) / 2) * width, frac, width=width, color=color(c), label=c)
        if not any_data:
            _no_data(ax, "no HER controller passed the > 90 % success rule (n/a)")
        ax.plot([3], [paper.COACTIVATION_EXACTLY_3.number], marker="D", color="k", ls="none",
                label=paper.COACTIVATION_EXACTLY_3.label("{:.2f}") + " at n = 3")
        ax.text(0.98, 0.72, f"paper: > 3 active: {paper.COACTIVATION_MORE_THAN_3.value} (§III.D)",
                transform=ax.transAxes, ha="right", fontsize=7.5)
        ax.set(title=f"{letter}  {100 * s:g} % muscle force", xlabel="muscles active (> 10 %) at a time step",
               ylabel="fraction of time steps", ylim=(0, 1), xticks=x)
        ax.legend(loc="upper right", framealpha=0.9)
    fig.suptitle("Supplementary Fig 3 (reproduced): number of coactivated muscles, HER controllers with "
                 "> 90 % success", fontsize=9.5)
    fig.tight_layout()
    return save(fig, path, dpi)


@styled
def backend_curves(main_bands: tuple[pd.DataFrame, pd.DataFrame], ref_bands: tuple[pd.DataFrame, pd.DataFrame],
                   conditions: list[str], strength: float, labels: tuple[str, str], path: Path,
                   dpi: int = DPI) -> Path:
    """Learning curves of the two training backends per condition: success (top), time to target (bottom).

    ``main_bands`` / ``ref_bands``: (success band, time-to-target band) of ``results.curve_bands``.
    """
    ncols = max(1, len(conditions))
    fig, axes = _figure(ncols, 2, size=(5.2 * ncols, 7.0))
    curves = [(*main_bands, labels[0], None), (*ref_bands, labels[1], "0.15")]
    for j, c in enumerate(conditions):
        top, bottom = axes[0][j], axes[1][j]
        for sb, tb, label, shade in curves:
            col = shade or color(c)
            s_cell = _cell(sb, c, strength)
            n = int(s_cell["n"].max()) if len(s_cell) else 0
            _band(top, s_cell, "sim_minutes", col, f"{label} (n={n})")
            _band(bottom, _cell(tb, c, strength), "sim_minutes", col, f"_{label}")
        top.legend(loc="lower right")
        top.set(title=f"{c}, {100 * strength:g} % force: fraction success", xlabel="simulated training [min]",
                ylabel="fraction success", ylim=(-0.02, 1.05))
        bottom.set(title=f"{c}: time to target (runs with a value)", xlabel="simulated training [min]",
                   ylabel="time to target [s]", ylim=(0.0, 1.0))
    if not conditions:
        _no_data(axes[0][0], "no reference runs (n/a)")
    fig.suptitle("Training backends compared: median over seeds, band = 25th-75th percentile", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.96))
    return save(fig, path, dpi)


@styled
def readings_heatmap(rows: list[str], readings: list[str], moves: np.ndarray, agree: np.ndarray, path: Path,
                     dpi: int = DPI) -> Path:
    """Rows x readings: what each reading moves against its baseline (colour) and whether it agrees (mark).

    ``moves``: +1 moved toward the paper (Holm p < 0.05), -1 away, 0 not moved, nan not measured;
    ``agree``: 1 the reading's value agrees with the paper, 0 it differs, nan n/a.
    """
    from matplotlib.colors import ListedColormap

    h = max(3.0, 0.28 * len(rows) + 2.4)
    w = max(5.0, 0.42 * len(readings) + 3.6)
    fig, ax = plt.subplots(figsize=(w, h))
    cmap = ListedColormap(["#d6604d", "#f0f0f0", "#4daf4a"])  # away, not moved, toward
    shown = np.ma.masked_invalid(moves)
    cmap.set_bad("white")
    ax.imshow(shown, cmap=cmap, vmin=-1.5, vmax=1.5, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(readings)):
            if np.isnan(moves[i, j]):
                ax.text(j, i, "·", ha="center", va="center", fontsize=7, color="0.6")
            elif not np.isnan(agree[i, j]):
                ax.text(j, i, "✓" if agree[i, j] else "✗", ha="center", va="center", fontsize=8,
                        color="black" if agree[i, j] else "0.35")
    ax.set_xticks(range(len(readings)), readings, rotation=60, ha="right", fontsize=7.5)
    ax.set_yticks(range(len(rows)), rows, fontsize=7.5)
    ax.set_xticks(np.arange(-0.5, len(readings)), minor=True)
    ax.set_yticks(np.arange(-0.5, len(rows)), minor=True)
    ax.grid(which="minor", color="white", linewidth=1.2)
    ax.grid(which="major", visible=False)
    ax.tick_params(which="minor", length=0)
    ax.set_title("Readings against the baseline of the same seeds: green = moved toward the paper, red = away "
                 "(Holm p < 0.05),\ngrey = not moved, · = not measured; ✓ / ✗ = the reading's value agrees / "
                 "differs with the paper", fontsize=8)
    fig.tight_layout()
    return save(fig, path, dpi)
