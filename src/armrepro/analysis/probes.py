"""Physical probes of an arm, without learning: how fast it can move the hand, where constant
excitations park it, and how often a hand parked there acquires a target by chance.

These are the measurements that tell one arm reading from another before any training: a reading
that changes the peak hand speed changes the time to target a controller can reach, and a reading
that changes where an idle or untrained controller parks the hand changes the success rate of the
controllers that never learned (a still hand inside the target is a success).

    python -m armrepro.analysis.probes              # the paper's arm at 100 % and 50 % strength
    python -m armrepro.analysis.probes --readings   # every arm reading (conf/reading/) side by side
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from armrepro.analysis.behaviour import on_stop as joint_on_stop
from armrepro.arm.kinematics import endpoint
from armrepro.arm.params import DEFAULT_STRENGTH, MUSCLE_CODES, N_MUSCLES, ArmParams

#: Single agonist sets at full excitation from rest, with their start postures [deg]: the patterns
#: whose peak hand speeds docs/model.md ("Physical probes") tabulates.
PEAK_PATTERNS: dict[str, tuple[tuple[str, ...], tuple[float, float]]] = {
    "BRA": (("BRA",), (55.0, 20.0)),
    "AD+BRA+BIC": (("AD", "BRA", "BIC"), (20.0, 20.0)),
    "AD": (("AD",), (20.0, 55.0)),
    "TRIsh": (("TRIsh",), (55.0, 90.0)),
}


def excitation(muscles: Sequence[str], level: float = 1.0) -> np.ndarray:
    """Excitation vector (6,) with the muscles named by their codes (AD, PD, BRA, TRIsh, BIC, TRIl) at ``level``."""
    u = np.zeros(N_MUSCLES)
    for m in muscles:
        if m not in MUSCLE_CODES:
            raise ValueError(f"unknown muscle {m!r}; the muscles are {', '.join(MUSCLE_CODES)}")
        u[MUSCLE_CODES.index(m)] = level
    return u


def hand_velocity(p: ArmParams, x: np.ndarray) -> np.ndarray:
    """Hand velocity (..., 2) [m/s] of arm states x (..., 10): the Jacobian times the joint velocities."""
    q1, q12 = x[..., 0], x[..., 0] + x[..., 1]
    d1, d12 = x[..., 2], x[..., 2] + x[..., 3]
    l1, l2 = p.upper_arm_length, p.endpoint_from_elbow
    return np.stack([-l1 * np.sin(q1) * d1 - l2 * np.sin(q12) * d12,
                     l1 * np.cos(q1) * d1 + l2 * np.cos(q12) * d12], axis=-1)


def peak_hand_speed(p: ArmParams, u: np.ndarray, q0: Sequence[float], duration: float = 0.3,
                    n_sub: int = 20) -> tuple[float, float]:
    """Peak hand speed [m/s] and the time [s] it is reached, sampled every control step, within
    ``duration`` [s] of constant excitations u (6,) from rest at joint angles q0 [rad]."""
    from armrepro.arm.simulate import rest_state, step

    x = rest_state(np.asarray(q0, dtype=np.float64))
    best, at = 0.0, 0.0
    for k in range(1, int(round(duration / p.dt)) + 1):
        x = step(p, x, u, n_sub=n_sub)
        v = float(np.hypot(*hand_velocity(p, x)))
        if v > best:
            best, at = v, k * p.dt
    return best, at


@dataclass(frozen=True)
class Parking:
    """Where constant excitations leave the hand after ``duration`` seconds, over many start postures."""

    level: float  # the constant excitation of every muscle
    q_final: np.ndarray  # (n, 2) [rad] final joint angles
    on_stop: np.ndarray  # (n,) bool: a joint is at its limit
    speed: np.ndarray  # (n,) [m/s] final hand speed
    chance: np.ndarray  # (n,) fraction of random targets whose region holds the parked hand

    @property
    def chance_success(self) -> float:
        """Expected success rate of a controller that holds the hand still where it parked."""
        return float(self.chance.mean())

    @property
    def stop_share(self) -> float:
        """Share of start postures that end with a joint on its limit."""
        return float(self.on_stop.mean())


def park(p: ArmParams, level: float, *, goal_low: float = math.radians(20.0),
         goal_high: float = math.radians(90.0), target_radius: float = 0.075, duration: float = 5.0,
         n_starts: int = 64, n_targets: int = 4000, n_sub: int = 20, seed: int = 0) -> Parking:
    """Hold every muscle at ``level`` for ``duration`` [s] from rest at postures drawn like the
    evaluation's start ([goal_low, goal_high]^2 [rad]); measure where the hand ends and the share of
    targets (drawn from the same distribution) within ``target_radius`` [m] of it."""
    from armrepro.arm.simulate import rest_state, step

    if not 0.0 <= level <= 1.0:
        raise ValueError(f"excitation level must be in [0, 1], got {level!r}")
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(goal_low, goal_high, size=(n_starts, 2))
    targets = endpoint(p, rng.uniform(goal_low, goal_high, size=(n_targets, 2)))
    x = rest_state(q0)
    u = np.full((n_starts, N_MUSCLES), float(level))
    for _ in range(int(round(duration / p.dt))):
        x = step(p, x, u, n_sub=n_sub)
    q = x[:, :2].copy()
    on_stop = joint_on_stop(q, p.q_min, p.q_max, tol=1e-9)
    hand = endpoint(p, q)
    dist = np.linalg.norm(hand[:, None, :] - targets[None, :, :], axis=-1)
    return Parking(level=float(level), q_final=q, on_stop=on_stop,
                   speed=np.hypot(*hand_velocity(p, x).T), chance=(dist < target_radius).mean(axis=1))


def fixed_controller_reaches(p: ArmParams, n_reaches: int = 100, seed: int = 0, n_sub: int = 20,
                             target_radius: float = 0.075) -> tuple[float, float]:
    """(success rate, median time to target [s]) of the fixed joint-space reach controller
    (:class:`armrepro.demo.joint_controller.JointSpaceController`, default gains) over ``n_reaches``
    reaches of the paper's task on arm ``p``: the time scale the arm allows a simple controller."""
    from armrepro.demo.joint_controller import JointSpaceController
    from armrepro.runs.evaluation import run_reaches
    from armrepro.task import ArmReachEnv
    from armrepro.task.settings import EnvConf

    env = ArmReachEnv(EnvConf(n_sub=n_sub, target_radius=target_radius), strength=p.strength, params=p)
    rows = run_reaches(JointSpaceController(env), env, n_reaches, seed)
    ttt = rows.loc[rows["success"].astype(bool), "time_to_target"]
    return float(rows["success"].mean()), float(ttt.median()) if len(ttt) else math.nan


def _strongest_first() -> list[float]:
    """The paper study's muscle strengths (``conf/sweep/strengths/paper.yaml``), strongest first."""
    from armrepro.study.sweep import study_strengths

    return sorted(study_strengths(), reverse=True)


def report(p: ArmParams, strengths: Sequence[float] | None = None, n_sub: int = 20) -> str:
    """The probes of arm ``p`` at each strength (default: the study's), as a markdown text."""
    strengths = _strongest_first() if strengths is None else strengths
    lines = ["## Peak hand speed, single agonist set at full excitation from rest (0.3 s)", "",
             "| pattern | start (deg) | " + " | ".join(f"s = {s:g}: peak [m/s] at [s]" for s in strengths) + " |",
             "|---|---|" + "---|" * len(strengths)]
    for name, (muscles, q0) in PEAK_PATTERNS.items():
        cells = []
        for s in strengths:
            v, t = peak_hand_speed(replace(p, strength=s), excitation(muscles), np.radians(q0), n_sub=n_sub)
            cells.append(f"{v:.2f} at {t:.2f}")
        lines.append(f"| {name} | ({q0[0]:g}, {q0[1]:g}) | " + " | ".join(cells) + " |")
    lines += ["", "## The fixed joint-space reach controller (100 reaches, 7.5 cm targets)", "",
              "| strength | success | median time to target [s] |", "|---|---|---|"]
    for s in strengths:
        ok, ttt = fixed_controller_reaches(replace(p, strength=s), n_sub=n_sub)
        lines.append(f"| {s:g} | {ok:.2f} | {ttt:.2f} |")
    lines += ["", "## Where constant excitation parks the hand (5 s, 64 evaluation start postures)", "",
              "| strength | excitation | mean final angles (deg) | on a joint stop | chance success of a still hand |",
              "|---|---|---|---|---|"]
    for s in strengths:
        for level in (0.0, 0.5):
            r = park(replace(p, strength=s), level, n_sub=n_sub)
            q = np.degrees(r.q_final.mean(axis=0))
            lines.append(f"| {s:g} | {level:g} | ({q[0]:.1f}, {q[1]:.1f}) | {r.stop_share:.0%} | "
                         f"{r.chance_success:.3f} |")
    return "\n".join(lines) + "\n"


def reading_arm(reading: str, strength: float = DEFAULT_STRENGTH) -> tuple[ArmParams, int]:
    """The arm (at ``strength``) and Euler sub-steps a training run under ``reading`` would use."""
    from armrepro.config import arm_params, compose_config

    c = compose_config(["profile=smoke", f"strength={strength}", f"reading={reading}"])
    return arm_params(c), int(c.env.n_sub)


def arm_readings() -> list[str]:
    """The readings (conf/reading/) that change the arm or its integration, baseline first."""
    from importlib.resources import files

    names = sorted(p.name[:-5] for p in files("armrepro.conf").joinpath("reading").iterdir()
                   if p.name.endswith(".yaml"))
    base = reading_arm("baseline")
    return ["baseline"] + [r for r in names if r != "baseline" and reading_arm(r) != base]


def readings_table(readings: Sequence[str], strengths: Sequence[float] | None = None) -> str:
    """One row per reading and strength (default: the study's): peak hand speeds, the fixed controller, parking (markdown)."""
    strengths = _strongest_first() if strengths is None else strengths
    lines = ["| reading | strength | peak hand speed AD / TRIsh [m/s] | fixed controller: success, median time "
             "to target [s] | relaxed arm: chance success | 0.5 excitation: on a stop, chance success |",
             "|---|---|---|---|---|---|"]
    for r in readings:
        for s in strengths:
            p, n_sub = reading_arm(r, s)
            (m_ad, q_ad), (m_tri, q_tri) = PEAK_PATTERNS["AD"], PEAK_PATTERNS["TRIsh"]
            v_ad = peak_hand_speed(p, excitation(m_ad), np.radians(q_ad), n_sub=n_sub)[0]
            v_tri = peak_hand_speed(p, excitation(m_tri), np.radians(q_tri), n_sub=n_sub)[0]
            ok, ttt = fixed_controller_reaches(p, n_sub=n_sub)
            relaxed, half = park(p, 0.0, n_sub=n_sub), park(p, 0.5, n_sub=n_sub)
            lines.append(f"| {r} | {s:g} | {v_ad:.2f} / {v_tri:.2f} | {ok:.2f}, {ttt:.2f} | "
                         f"{relaxed.chance_success:.3f} | {half.stop_share:.0%}, {half.chance_success:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m armrepro.analysis.probes``: print the probes of the paper's arm."""
    from armrepro.cli.overrides import CliParser  # errors: one line, exit status 1, the closest option

    ap = CliParser(prog="python -m armrepro.analysis.probes", description=__doc__.split("\n\n")[0],
                   formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--strength", type=float, nargs="+", default=_strongest_first(),
                    help="muscle strengths (1 = 100 %%; default: the paper study's, conf/sweep/strengths/paper.yaml)")
    ap.add_argument("--n-sub", type=int, default=20, help="Euler sub-steps per 20 ms control step")
    ap.add_argument("--readings", nargs="*", metavar="NAME", default=None,
                    help="instead: one table comparing these readings (conf/reading/; no names: every reading "
                         "that changes the arm)")
    a = ap.parse_args(argv)
    if a.readings:  # each reading is a training override: a misspelled one exits 1 with did-you-mean
        from armrepro.cli.overrides import exit_on_bad_overrides

        for r in a.readings:
            exit_on_bad_overrides(ap.prog, ["profile=smoke", f"reading={r}"])
    try:
        if a.readings is not None:
            sys.stdout.write(readings_table(a.readings or arm_readings(), a.strength))
            return 0
        sys.stdout.write(report(ArmParams(), a.strength, a.n_sub))
    except ValueError as e:
        ap.error(str(e))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
