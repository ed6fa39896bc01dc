"""Fig 1: the arm model drawn from :class:`armrepro.arm.ArmParams` (not the paper's image).

Seen from above as in the paper's Fig 1: shoulder at the origin, +x to the right, +y anterior;
upper arm blue, forearm orange. Each muscle is a line offset from the bones by its constant moment
arm at every joint it crosses, on the side its sign gives (+, counter-clockwise side = flexor):
a constant moment arm is a cable wound on a pulley of that radius around the joint, so the line
passes each crossed joint at exactly |r| [m]. Where the line lies on the inside of a bend it cuts
the corner at the two offset lines' intersection, outside it follows the pulley arc. Only the
offsets come from the model; where the lines start and end (``ATTACHMENTS``) is drawing only (with
constant moment arms the model has no attachment points).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Arc, Ellipse

from armrepro.arm import MUSCLE_CODES, MUSCLE_NAMES, ArmParams
from armrepro.report.figures import (BODY_DEPTH_PER_HEIGHT, BODY_HALF_WIDTH_PER_HEIGHT, DPI, FOREARM_COLOR,
                                     UPPER_ARM_COLOR, save, styled)

#: drawing only: (origin, insertion) of each muscle's line [m]: the origin this far before the
#: first joint it crosses (into the torso for shoulder muscles), the insertion this far past the
#: last one, in MUSCLE_NAMES order [chosen]
ATTACHMENTS: tuple[tuple[float, float], ...] = ((0.05, 0.14), (0.05, 0.14), (0.16, 0.05), (0.18, 0.035),
                                                (0.10, 0.07), (0.10, 0.045))
MUSCLE_COLORS: tuple[str, ...] = ("#e377c2", "#9467bd", "#d62728", "#8c564b", "#bc4fa0", "#17becf")
LETTERS = "ABCDEF"  # the paper's Fig 1 labels, in its (and our) muscle order
ARC_POINTS = 24


@dataclass(frozen=True)
class Skeleton:
    """Joint positions [m] of a posture: shoulder (origin), elbow, hand endpoint; segment directions."""

    shoulder: np.ndarray
    elbow: np.ndarray
    hand: np.ndarray
    directions: tuple[np.ndarray, np.ndarray, np.ndarray]  # torso (+x), upper arm, forearm (unit)


def posture(arm: ArmParams) -> tuple[float, float]:
    """The drawn posture (q1, q2) [rad]: the muscles' optimal-length posture ``q_opt`` (55°, 55° by default)."""
    return float(arm.q_opt[0]), float(arm.q_opt[1])


def skeleton(arm: ArmParams, q: tuple[float, float]) -> Skeleton:
    """Joint positions of posture ``q`` [rad] (L1 = upper-arm length, L2e = elbow to hand endpoint)."""
    u1 = np.array([math.cos(q[0]), math.sin(q[0])])
    u2 = np.array([math.cos(q[0] + q[1]), math.sin(q[0] + q[1])])
    elbow = arm.upper_arm_length * u1
    return Skeleton(np.zeros(2), elbow, elbow + arm.endpoint_from_elbow * u2, (np.array([1.0, 0.0]), u1, u2))


def _normal(u: np.ndarray) -> np.ndarray:
    return np.array([-u[1], u[0]])  # counter-clockwise normal: the + (flexor) side


def _corner(joint: np.ndarray, r: float, u_in: np.ndarray, u_out: np.ndarray) -> list[np.ndarray]:
    """Where a line offset by ``r`` turns at a joint: the offset lines' intersection or the pulley arc."""
    n_in, n_out = _normal(u_in), _normal(u_out)
    phi = math.atan2(u_in[0] * u_out[1] - u_in[1] * u_out[0], float(u_in @ u_out))
    if r * phi > 0:  # inside the bend
        return [joint + r * (n_in + n_out) / (1.0 + math.cos(phi))]
    start = math.atan2(*(r * n_in)[::-1])
    return [joint + abs(r) * np.array([math.cos(t), math.sin(t)])
            for t in np.linspace(start, start + phi, ARC_POINTS)]


def muscle_path(arm: ArmParams, i: int, q: tuple[float, float]) -> np.ndarray:
    """Polyline (k, 2) [m] of muscle ``i`` at posture ``q``; empty (0, 2) if it crosses no joint."""
    sk = skeleton(arm, q)
    r = arm.moment_arm_matrix[i]
    crossed = [j for j in (0, 1) if r[j] != 0.0]
    if not crossed:
        return np.empty((0, 2))
    joints, u = (sk.shoulder, sk.elbow), sk.directions
    first, last = crossed[0], crossed[-1]
    back, forward = ATTACHMENTS[i]
    pts = [joints[first] - back * u[first] + r[first] * _normal(u[first])]
    for j in crossed:
        pts += _corner(joints[j], float(r[j]), u[j], u[j + 1])
    pts.append(joints[last] + forward * u[last + 1] + r[last] * _normal(u[last + 1]))
    return np.array(pts)


def role(r_shoulder: float, r_elbow: float) -> str:
    """What a muscle does from its moment arms [m]: e.g. 'shoulder flexor' or 'biarticular: flexes both'."""
    acts = [f"{joint} {'flexor' if r > 0 else 'extensor'}" for joint, r in (("shoulder", r_shoulder),
                                                                            ("elbow", r_elbow)) if r != 0]
    if len(acts) == 2 and (r_shoulder > 0) == (r_elbow > 0):
        return f"biarticular: {'flexes' if r_shoulder > 0 else 'extends'} both"
    return ("biarticular: " if len(acts) == 2 else "monoarticular: ") + ", ".join(acts) if acts else "crosses no joint"


def _arm(r: float) -> str:
    return f"{r:+.3f}" if r != 0 else "0 (not crossed)"


def muscle_rows(arm: ArmParams) -> list[list[str]]:
    """Per muscle: letter, code, name, shoulder and elbow moment arm [m], F_max at strength 1 [N], role."""
    r = arm.moment_arm_matrix
    return [[LETTERS[i], MUSCLE_CODES[i], MUSCLE_NAMES[i].replace("_", " "), _arm(r[i, 0]), _arm(r[i, 1]),
             f"{arm.f_max[i]:.0f}", role(float(r[i, 0]), float(r[i, 1]))] for i in range(len(MUSCLE_NAMES))]


MUSCLE_HEADERS = ["", "muscle", "name", "r shoulder [m]", "r elbow [m]", "F_max [N], strength 1", "action"]


def _angle_arc(ax: plt.Axes, centre: np.ndarray, radius: float, start: float, span: float, text: str) -> None:
    ax.add_patch(Arc(tuple(centre), 2 * radius, 2 * radius, theta1=math.degrees(min(start, start + span)),
                     theta2=math.degrees(max(start, start + span)), color="0.2", lw=0.9))
    mid = start + span / 2
    ax.text(*(centre + 1.35 * radius * np.array([math.cos(mid), math.sin(mid)])), text, ha="center",
            va="center", fontsize=8)


@styled
def arm_model(arm: ArmParams, path: Path, dpi: int = DPI) -> Path:
    """Fig 1: body, segments, joints, joint angles and the six muscles' lines, with the muscle table."""
    q = posture(arm)
    sk = skeleton(arm, q)
    fig = plt.figure(figsize=(12.5, 5.6))
    ax = fig.add_axes((0.05, 0.09, 0.36, 0.78))
    tab = fig.add_axes((0.43, 0.09, 0.56, 0.78))
    hw = BODY_HALF_WIDTH_PER_HEIGHT * arm.height
    ax.add_patch(Ellipse((-hw, 0.0), 2 * hw, BODY_DEPTH_PER_HEIGHT * arm.height, facecolor="#aec7e8",
                         edgecolor="#1f77b4", alpha=0.5, lw=1.0))
    ax.plot(*np.c_[sk.shoulder, sk.elbow], color=UPPER_ARM_COLOR, lw=5, solid_capstyle="round", zorder=3)
    ax.plot(*np.c_[sk.elbow, sk.hand], color=FOREARM_COLOR, lw=5, solid_capstyle="round", zorder=3)
    for j in (sk.shoulder, sk.elbow):
        ax.plot(*j, "o", color="white", mec="k", ms=7, zorder=5)
    ax.plot(*sk.hand, "o", color=FOREARM_COLOR, mec="k", ms=5, zorder=5)
    drawn = [sk.shoulder, sk.elbow, sk.hand]
    for i in range(len(MUSCLE_NAMES)):
        p = muscle_path(arm, i, q)
        if not len(p):
            continue
        drawn += list(p)
        r = arm.moment_arm_matrix[i]
        flexor = (r[0] if r[0] != 0 else r[1]) > 0
        ax.plot(p[:, 0], p[:, 1], color=MUSCLE_COLORS[i], lw=1.8, ls="-" if flexor else "--", zorder=4)
        ax.text(*(p[0] + np.array([-0.008, 0.0])), LETTERS[i], color=MUSCLE_COLORS[i], fontsize=9,
                fontweight="bold", ha="right", va="center", zorder=6)
    u1, u2 = sk.directions[1], sk.directions[2]
    ax.plot(*np.c_[sk.elbow, sk.elbow + 0.09 * u1], color="0.5", lw=0.8, ls=":")
    _angle_arc(ax, sk.shoulder, 0.07, 0.0, q[0], f"θ1 = {math.degrees(q[0]):.0f}°")
    _angle_arc(ax, sk.elbow, 0.06, q[0], q[1], f"θ2 = {math.degrees(q[1]):.0f}°")
    for a, b, u, gap, text in ((sk.shoulder, sk.elbow, u1, 0.13, f"upper arm\nL1 = {arm.upper_arm_length:.3f} m"),
                               (sk.elbow, sk.hand, u2, 0.075,
                                f"forearm + hand\nL2e = {arm.endpoint_from_elbow:.3f} m")):
        ax.text(*((a + b) / 2 + gap * np.array([u[1], -u[0]])), text, fontsize=7.5, ha="center", va="center")
    pts = np.vstack(drawn)
    lo, hi = pts.min(axis=0) - 0.06, pts.max(axis=0) + 0.06
    span = float(max(hi - lo))
    c = (lo + hi) / 2
    ax.set(xlim=(c[0] - span / 2, c[0] + span / 2), ylim=(c[1] - span / 2, c[1] + span / 2), aspect="equal",
           xlabel="x [m] (right)", ylabel="y [m] (anterior)")
    ax.set_title("Seen from above; each muscle line is offset from the bones by its\nmoment arm "
                 "(solid = flexor, dashed = extensor; letters at the lines' origins)", fontsize=8.5)
    tab.axis("off")
    widths = [0.03, 0.07, 0.17, 0.13, 0.12, 0.18, 0.30]
    t = tab.table(cellText=muscle_rows(arm), colLabels=MUSCLE_HEADERS, loc="center", cellLoc="left",
                  colWidths=widths)
    t.auto_set_font_size(False)
    t.set_fontsize(7.5)
    t.scale(1.0, 1.7)
    for i in range(len(MUSCLE_NAMES)):
        t[i + 1, 0].get_text().set_color(MUSCLE_COLORS[i])
        t[i + 1, 0].get_text().set_fontweight("bold")
    tab.set_title(f"Moment arms [m] (+ = flexes the joint) and maximum isometric force at strength 1.0\n"
                  f"drawn posture q = ({math.degrees(q[0]):.0f}°, {math.degrees(q[1]):.0f}°) = q_opt, the muscles' "
                  "optimal-length posture", fontsize=8.5)
    fig.suptitle("Fig 1 (drawn from armrepro's ArmParams, not the paper's image): the 2-joint, 6-muscle arm",
                 fontsize=10, y=0.985)
    return save(fig, path, dpi)
