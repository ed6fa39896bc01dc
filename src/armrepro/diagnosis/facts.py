"""The diagnosis numbers documents quote (``<!--fact:diagnosis.*-->``), computed from its committed tables.

Keys (``<g>`` is ``failed`` or ``trained``; medians over the runs of the group):

* ``diagnosis.runs`` — "failed/all"; ``diagnosis.<g>.pre_tanh`` — median |pre-tanh| on the stored observations;
  ``.zero_grad`` — share of action components whose float32 tanh gradient is exactly 0; ``.frozen`` — runs whose
  actor gets exactly no gradient on any stored row; ``.dq_da`` — |dQ/da| at saturated components; ``.inward`` —
  share of those pointing back into the range; ``.tanh_log10`` — log10 of the exact tanh factor;
  ``.relabel_inside`` / ``.real_inside`` — share of HER relabels / real transitions rewarded as inside;
  ``.goal_box`` — share of achieved goals inside the target box; ``.on_stop`` — share of steps on a joint stop;
  ``.ever_on_bounds`` — runs with an evaluation on the bounds;
* ``diagnosis.drive.<g>.<stops>.<metric>`` — the final actors driven on the rigid / clamp arm (relabel_inside,
  goal_box, success);
* ``diagnosis.curves.<study>.on_bounds.<minutes>`` — share of a study's DDPG-HER runs at 100 % whose evaluation
  is on the bounds; ``diagnosis.curves.<study>.stuck`` — runs on the bounds from some evaluation to the end;
  ``diagnosis.curves.<study>.all_off`` — share of the on-bounds evaluations with every command at 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

RUNS_FILE = "runs.csv"
CURVES_FILE = "curves.csv"
CURVE_RUNS_FILE = "curve_runs.csv"

_MEDIANS = {  # key: (column, format)
    "pre_tanh": ("real_pre_tanh_abs_median", "{:.0f}"),
    "zero_grad": ("real_zero_grad_share", "{:.2f}"),
    "dq_da": ("real_dq_da_abs_median_at_bounds", "{:.2f}"),
    "inward": ("real_dq_da_inward_share_at_bounds", "{:.2f}"),
    "tanh_log10": ("real_tanh_factor_log10_median", "{:.0f}"),
    "relabel_inside": ("relabel_inside_share", "{:.2f}"),
    "real_inside": ("real_inside_share", "{:.2f}"),
    "goal_box": ("achieved_in_goal_box_share", "{:.2f}"),
    "on_stop": ("on_a_stop_share", "{:.2f}"),
    "policy_sat": ("policy_sat_share", "{:.2f}"),
}
_DRIVE = {"relabel_inside": "relabel_inside_share", "goal_box": "achieved_in_goal_box_share",
          "success": "real_success_share", "on_stop": "on_a_stop_share"}


def _bool(s: pd.Series) -> pd.Series:
    return s.map(lambda v: str(v).strip().lower() in {"true", "1", "1.0"}).astype(bool)


def run_facts(runs: pd.DataFrame) -> dict[str, str]:
    """``diagnosis.runs`` and the per-group medians and counts of a ``runs.csv`` table."""
    tr = _bool(runs["trained"])
    out = {"diagnosis.runs": f"{int((~tr).sum())}/{len(runs)}"}
    for name, g in (("failed", runs[~tr]), ("trained", runs[tr])):
        if g.empty:
            continue
        for key, (col, fmt) in _MEDIANS.items():
            out[f"diagnosis.{name}.{key}"] = fmt.format(float(np.nanmedian(g[col].astype(float))))
        frozen = (g["real_actor_out_grad_norm"] == 0) & (g["relabelled_actor_out_grad_norm"] == 0)
        out[f"diagnosis.{name}.frozen"] = f"{int(frozen.sum())}/{len(g)}"
        out[f"diagnosis.{name}.ever_on_bounds"] = f"{int((g['evals_on_bounds'] > 0).sum())}/{len(g)}"
        for stops in ("rigid", "clamp"):
            for key, col in _DRIVE.items():
                c = f"drive_{stops}_{col}"
                if c in g:
                    out[f"diagnosis.drive.{name}.{stops}.{key}"] = f"{float(np.nanmedian(g[c].astype(float))):.2f}"
    return out


def curve_facts(curves: pd.DataFrame, curve_runs: pd.DataFrame) -> dict[str, str]:
    """``diagnosis.curves.<study>.*`` of the DDPG-HER runs at 100 % force."""
    out = {}
    c = curves[(curves["group"] == "all") & (curves["strength"] == 1.0)]
    for (study, minutes), g in c.groupby(["study", "sim_minutes"]):
        out[f"diagnosis.curves.{study}.on_bounds.{minutes:g}"] = f"{float(g['share_on_bounds'].iloc[0]):.2f}"
    for study, g in c.groupby("study"):
        on = float((g["share_on_bounds"] * g["n_runs"]).sum())
        off = float((g["share_all_off"] * g["n_runs"]).sum())
        out[f"diagnosis.curves.{study}.all_off"] = f"{off / on:.2f}" if on > 0 else "–"
    r = curve_runs[curve_runs["strength"] == 1.0]
    for study, g in r.groupby("study"):
        out[f"diagnosis.curves.{study}.stuck"] = f"{int(g['on_bounds_from_step'].notna().sum())}/{len(g)}"
    return out


def compute(directory: Path) -> dict[str, str]:
    """Every ``diagnosis.*`` fact of a published diagnosis directory ({} when it has no tables)."""
    d = Path(directory)
    out: dict[str, str] = {}
    if (d / RUNS_FILE).is_file():
        out |= run_facts(pd.read_csv(d / RUNS_FILE))
    if (d / CURVES_FILE).is_file() and (d / CURVE_RUNS_FILE).is_file():
        out |= curve_facts(pd.read_csv(d / CURVES_FILE), pd.read_csv(d / CURVE_RUNS_FILE))
    return out


__all__ = ["CURVES_FILE", "CURVE_RUNS_FILE", "RUNS_FILE", "compute", "curve_facts", "run_facts"]
