"""``python -m armrepro.arm [overrides]``: print the arm parameters a run with these overrides uses.

    python -m armrepro.arm                       # the paper's arm at strength 1
    python -m armrepro.arm strength=0.5          # every F_max (and the passive force) halved
    python -m armrepro.arm arm.t_act=0.02 env.n_sub=10
    python -m armrepro.arm arm=myarm             # conf/arm/myarm.yaml

The overrides are the training entry point's (``python -m armrepro``): the config is composed from
``armrepro.conf`` with Hydra's Compose API and validated exactly as for training
(:func:`armrepro.config.compose_config`), then turned into the run's ``ArmParams``
(:func:`armrepro.config.arm_params`). Values are printed in SI units (angles also in degrees),
derived ones (segment lengths, masses, inertias, V_max, scaled forces) computed as the simulator
computes them. The equations and the source of every value: docs/model.md.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence

from armrepro.arm.params import MUSCLE_CODES, MUSCLE_NAMES, ArmParams

DESCRIPTION = "Print the resolved arm parameters a training run with these Hydra overrides uses."


def muscle_label(name: str) -> str:
    """A muscle's name as words: ``triceps_short_head`` -> ``triceps short head``."""
    return name.replace("_", " ")


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.1f} deg"


def stops_label(p: ArmParams) -> str:
    """One line on the joint-stop model of ``p`` (``ArmParams.joint_stops``; docs/model.md, "Joint limits")."""
    if p.joint_stops == "soft":
        return (f"MuJoCo's soft limits, time constant {p.limit_timeconst:g} s, damping ratio {p.limit_dampratio:g}, "
                f"solimp {list(p.limit_solimp)}")
    if p.joint_stops == "clamp":
        return "MotorNet's clamp; the other joint keeps the free arm's acceleration"
    return "rigid unilateral constraints, inelastic impact"


def format_params(p: ArmParams, n_sub: int) -> str:
    """The parameter tables of arm ``p`` (SI units) stepped with ``n_sub`` Euler sub-steps, as text."""
    lines = [f"strength s = {p.strength:g}  (scales every F_max and the passive force; paper: 1.0 and 0.5)", ""]
    lines.append("Muscles (the order of actions, activations and every per-muscle list)")
    head = (f"  {'code':<6} {'muscle':<19} {'F_max [N]':>10} {'at s=1 [N]':>11} {'l_opt [m]':>10} "
            f"{'V_max [m/s]':>12} {'r_shoulder [m]':>15} {'r_elbow [m]':>12}")
    lines.append(head)
    for i, (code, name) in enumerate(zip(MUSCLE_CODES, MUSCLE_NAMES)):
        r_sh, r_el = p.moment_arms[i]
        lines.append(f"  {code:<6} {muscle_label(name):<19} {p.f_max_scaled[i]:>10.2f} {p.f_max[i]:>11.2f} "
                     f"{p.l_opt[i]:>10.4f} {p.v_max[i]:>12.3f} {r_sh:>+15.3f} {r_el:>+12.3f}")
    lines += [
        "  moment arms: + = the muscle increases that joint angle (flexion); constant over the posture",
        "  tendon: rigid, so a tendon slack length does not enter the dynamics (no such parameter)",
        f"  activation dynamics: T_act = {p.t_act:g} s, T_deact = {p.t_deact:g} s",
        f"  force-length width W = {p.fl_width:g}; force-velocity: Hill A = {p.fv_a_hill:g}, "
        f"eccentric plateau g_max = {p.fv_g_max:g}, V_max = {p.vmax_per_lopt:g} l_opt per s",
        f"  passive element: slack {p.pee_slack:g} l_opt, stiffness k_PE = {p.pee_stiffness:g}, "
        f"cap {p.pee_cap:g} F_max",
        f"  optimal-length posture q* = ({_deg(p.q_opt[0])}, {_deg(p.q_opt[1])})",
        "",
        f"Segments (Winter's ratios for body mass {p.body_mass:g} kg, height {p.height:g} m)",
        f"  {'segment':<16} {'length [m]':>11} {'mass [kg]':>10} {'COM [m]':>9} {'I_COM [kg m^2]':>15}",
        f"  {'upper arm':<16} {p.upper_arm_length:>11.5f} {p.upper_arm_mass:>10.3f} {p.upper_arm_com:>9.5f} "
        f"{p.upper_arm_inertia:>15.6f}",
        f"  {'forearm + hand':<16} {p.forearm_length:>11.5f} {p.forearm_mass:>10.3f} {p.forearm_com:>9.5f} "
        f"{p.forearm_inertia:>15.6f}",
        "  (COM measured from the proximal joint; forearm length is elbow to wrist)",
        f"  hand endpoint from the elbow L2e = {p.endpoint_from_elbow:g} m (hand length {p.hand_length:.5f} m)",
        "",
        f"Joint limits (arm.joint_stops = {p.joint_stops}: {stops_label(p)})",
    ]
    for j, joint in enumerate(("shoulder q1", "elbow q2")):
        lines.append(f"  {joint:<12} [{p.q_min[j]:.4f}, {p.q_max[j]:.4f}] rad = "
                     f"[{_deg(p.q_min[j])}, {_deg(p.q_max[j])}]")
    lines.append(f"  joint viscous damping {p.joint_damping:g} N m s/rad per joint")
    lines += ["", f"Integration: control step dt = {p.dt:g} s, {n_sub} forward-Euler sub-steps of "
                  f"{1e3 * p.dt / n_sub:g} ms (env.n_sub)"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the arm of the config composed with ``argv``'s overrides; exit status 0.

    A bad override (an unknown key or choice, with the closest valid one; a value out of range) or a bad
    argument ends with one ``python -m armrepro.arm: error: ...`` line and exit status 1, as every entry
    point that takes training overrides (:func:`armrepro.cli.overrides.exit_on_bad_overrides`).
    """
    from armrepro.cli.overrides import CliParser, exit_on_bad_overrides, fail, one_line

    parser = CliParser(prog="python -m armrepro.arm", description=DESCRIPTION,
                       epilog="Overrides as for training, e.g. strength=0.5 arm.t_act=0.02 "
                              "arm=myarm env.n_sub=10. Equations and sources: docs/model.md.")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides (key=value)")
    args = parser.parse_args(argv)
    exit_on_bad_overrides(parser.prog, list(args.overrides))

    from armrepro.config import arm_params, compose_config

    try:  # what the check leaves to composition (a sweep, a, b: one arm is printed, not a grid)
        cfg = compose_config(list(args.overrides))
        p = arm_params(cfg)
    except Exception as err:  # noqa: BLE001 - Hydra's, OmegaConf's and the config's errors, on one line
        fail(parser.prog, one_line(err))
    shown = " ".join(args.overrides) if args.overrides else "(none)"
    print(f"Arm of the composed training config, overrides: {shown}\n")
    print(format_params(p, int(cfg.env.n_sub)))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # output piped into e.g. `head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
