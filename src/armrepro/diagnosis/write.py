"""Write the diagnosis: per-run table, saturation-over-training tables, a summary and one figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from armrepro.diagnosis.facts import CURVE_RUNS_FILE, CURVES_FILE, RUNS_FILE
from armrepro.diagnosis.measure import STUCK_EPISODE_SHARE

SUMMARY_FILE = "summary.md"
FIGURE_FILE = "saturation.png"
EPISODES_FILE = "window_episodes.csv"

#: (column, what it is) of the summary's group table
SUMMARY_ROWS = (
    ("evals_on_bounds", "evaluations with every command exactly on a bound (of the learning curve's)"),
    ("policy_sat_share", "policy steps' commands saturated (<5 % or >95 %), stored window"),
    ("policy_all_sat_share", "policy steps with all six commands saturated, stored window"),
    ("real_pre_tanh_abs_median", "median |pre-tanh| of the final actor on the stored observations"),
    ("real_zero_grad_share", "action components whose float32 tanh gradient is exactly 0"),
    ("real_tanh_factor_log10_median", "log10 of the exact tanh factor 1 - tanh(u)^2 (median)"),
    ("real_dq_da_abs_median_at_bounds", "|dQ/da| of the final critic at saturated components"),
    ("real_dq_da_inward_share_at_bounds", "share of those gradients pointing back into the range"),
    ("real_actor_out_grad_norm", "norm of the actor loss gradient on its output layer (float32)"),
    ("relabelled_actor_out_grad_norm", "the same on HER-relabelled observations"),
    ("relabel_inside_share", "HER relabels rewarded as inside (+0.9), stored episodes"),
    ("real_inside_share", "real transitions with the hand inside the target"),
    ("achieved_in_goal_box_share", "achieved goals inside the target box [20, 90] deg^2"),
    ("on_a_stop_share", "steps with a joint within 1 deg of a stop"),
    ("hand_excursion_median_m", "hand's largest distance from where a reach started [m]"),
    ("drive_rigid_relabel_inside_share", "final actor driven on the rigid arm: relabels inside"),
    ("drive_clamp_relabel_inside_share", "the same actor on the clamp arm: relabels inside"),
    ("drive_rigid_achieved_in_goal_box_share", "rigid arm: achieved goals in the target box"),
    ("drive_clamp_achieved_in_goal_box_share", "clamp arm: achieved goals in the target box"),
    ("drive_rigid_real_success_share", "rigid arm: reaches that succeed"),
    ("drive_clamp_real_success_share", "clamp arm: reaches that succeed"),
)


def _median(g: pd.DataFrame, col: str) -> str:
    if col not in g or g.empty:
        return "–"
    v = pd.to_numeric(g[col], errors="coerce").dropna()
    if v.empty:
        return "–"
    q = np.percentile(v, [25, 50, 75])
    return f"{q[1]:.3g} [{q[0]:.3g}, {q[2]:.3g}]"


def summary(runs: pd.DataFrame, curves: pd.DataFrame, curve_runs: pd.DataFrame, command: str) -> str:
    """The summary markdown: groups side by side (median [IQR]), then saturation over training per study."""
    tr = runs["trained"].astype(bool)
    failed, ok = runs[~tr], runs[tr]
    lines = ["# DDPG-HER: why some seeds fail (diagnosis)", "",
             f"`{command}`", "",
             f"{len(runs)} runs: {len(failed)} failed (no success in the final evaluation), {len(ok)} trained. "
             "Measured on each run's end-of-training state: the final actor and critic, and the replay buffer, "
             f"which holds the last {int(runs['window_steps'].iloc[0])} real transitions (training steps "
             f"{int(runs['window_first_step'].min())}–{int(runs['window_first_step'].max() + runs['window_steps'].iloc[0])}"
             "), not the whole history. Chance levels of uniform random excitations (the 30 % exploration steps): "
             f"{runs['chance_sat_share'].iloc[0]:.2f} of commands saturated, "
             f"{runs['chance_all_sat_share'].iloc[0]:.0e} of steps with all six; policy shares below remove them.",
             "", "| measure | failed | trained |", "|---|---|---|"]
    for col, what in SUMMARY_ROWS:
        if col in runs:
            lines.append(f"| {what} (`{col}`) | {_median(failed, col)} | {_median(ok, col)} |")
    frozen = failed[(failed["real_actor_out_grad_norm"] == 0) & (failed["relabelled_actor_out_grad_norm"] == 0)]
    lines += ["", f"Failed runs whose actor gets exactly zero gradient on every stored row, real and relabelled: "
              f"{len(frozen)}/{len(failed)}. Stored episodes counted as stuck (at least {STUCK_EPISODE_SHARE:.0%} "
              "of steps with every command saturated): failed "
              f"{_median(failed, 'stuck_episode_share')}, trained {_median(ok, 'stuck_episode_share')}.", "",
              "## Saturation over training (learning curves)", "",
              "Share of DDPG-HER runs whose evaluation has every command exactly on a bound (mean return = that of k "
              "muscles at 1, the rest at 0, hand never inside; a lower bound), per simulated minute:", ""]
    c = curves[curves["group"] == "all"]
    steps = sorted(c["step"].unique())
    minutes = c.groupby("step")["sim_minutes"].first()
    lines += ["| study | force | runs | " + " | ".join(f"{minutes[s]:g} min" for s in steps)
              + " | on the bounds to the end |", "|---|---|---|" + "---|" * len(steps) + "---|"]
    for (study, strength), g in c.groupby(["study", "strength"], sort=False):
        by = g.set_index("step")["share_on_bounds"]
        r = curve_runs[(curve_runs["study"] == study) & (curve_runs["strength"] == strength)]
        stuck = f"{int(r['on_bounds_from_step'].notna().sum())}/{len(r)}"
        lines.append(f"| {study} | {strength:.0%} | {int(g['n_runs'].max())} | "
                     + " | ".join(f"{by.get(s, np.nan):.2f}" for s in steps) + f" | {stuck} |")
    lines += ["", f"Per run: `{RUNS_FILE}`; per study and evaluation: `{CURVES_FILE}`, `{CURVE_RUNS_FILE}`; "
              f"per stored episode: `{EPISODES_FILE}`; figure: `{FIGURE_FILE}`.", ""]
    return "\n".join(lines)


def figure(curves: pd.DataFrame, episodes: pd.DataFrame, path: Path, main_study: str) -> None:
    """Left: share of runs on the bounds per evaluation (``main_study``: failed vs trained; the others: all runs).
    Right: the stored window's reaches, policy steps with every command saturated."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2))
    c = curves[curves["strength"] == 1.0]
    styles = {"failed": "-", "trained": "--", "all": ":"}
    for i, (study, g) in enumerate(c.groupby("study", sort=False)):
        for group, gg in g.groupby("group"):
            if (group == "all") == (study == main_study):
                continue
            ax0.plot(gg["sim_minutes"], gg["share_on_bounds"], styles[group], marker="o", ms=3, color=f"C{i}",
                     label=f"{study}, {group} (n={int(gg['n_runs'].max())})")
    ax0.set(xlabel="simulated training time [min]", ylabel="share of runs on the bounds",
            title="DDPG-HER 100 %: evaluations with every command on a bound", ylim=(-0.03, 1.03))
    ax0.legend(fontsize=7)
    for group, color in (("failed", "C3"), ("trained", "C0")):
        g = episodes[episodes["trained"] == (group == "trained")]
        if g.empty:
            continue
        q = g.groupby("step")["policy_all_sat_share"].quantile([0.25, 0.5, 0.75]).unstack()
        ax1.plot(q.index / 1000, q[0.5], color=color, label=f"{group} (median, IQR; n={g['seed'].nunique()})")
        ax1.fill_between(q.index / 1000, q[0.25], q[0.75], color=color, alpha=0.2)
    ax1.axhline(1e-6, color="grey", lw=0.8, ls=":", label="uniform random steps (1e-6)")
    ax1.set(xlabel="training step [thousands] (stored replay window)",
            ylabel="policy steps with all 6 commands saturated", ylim=(-0.03, 1.03),
            title="per stored reach, random exploration removed")
    ax1.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_all(out: Path, runs: pd.DataFrame, episodes: pd.DataFrame, curves: pd.DataFrame,
              curve_runs: pd.DataFrame, command: str, main_study: str) -> list[Path]:
    """Write every file into ``out`` (created); returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / RUNS_FILE, out / EPISODES_FILE, out / CURVES_FILE, out / CURVE_RUNS_FILE, out / SUMMARY_FILE,
             out / FIGURE_FILE]
    runs.to_csv(paths[0], index=False, float_format="%.6g")
    episodes.to_csv(paths[1], index=False, float_format="%.4g")
    curves.to_csv(paths[2], index=False, float_format="%.6g")
    curve_runs.to_csv(paths[3], index=False)
    paths[4].write_text(summary(runs, curves, curve_runs, command), encoding="utf-8")
    figure(curves, episodes, paths[5], main_study)
    return paths


__all__ = ["EPISODES_FILE", "FIGURE_FILE", "SUMMARY_FILE", "figure", "summary", "write_all"]
