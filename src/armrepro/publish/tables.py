"""Paths and columns of the tidy tables the pipeline stages write (one place, used by all).

Every table is a CSV under ``outputs/`` with one row per run x reach, run x checkpoint, or
run x target radius. The run coordinates come first in every table: ``algo`` (ddpg|td3), ``her``
(bool), ``strength`` (1.0|0.5), ``seed`` (int) and ``condition`` (DDPG, DDPG-HER, TD3, TD3-HER).
Units: seconds, metres, radians; fractions in [0, 1].
"""

from __future__ import annotations

import gzip
from pathlib import Path

from armrepro.paths import OUTPUTS_ROOT, RUNS_DIR

RUN_COLUMNS = ["algo", "her", "strength", "seed", "condition"]

OUTPUTS = Path(OUTPUTS_ROOT)  # armrepro.paths: the one definition of the outputs root and the runs tree
RUNS_ROOT = OUTPUTS / RUNS_DIR

# --- evaluate -------------------------------------------------------------------------------
EVAL_DIR = OUTPUTS / "eval"
#: one row per run x reach of the 100-reach evaluation on 7.5 cm targets
EVAL_REACHES = EVAL_DIR / "reaches.csv"
EVAL_REACH_COLUMNS = RUN_COLUMNS + [
    "reach", "success", "time_to_target", "return", "n_steps", "start_q1", "start_q2",
    "target_q1", "target_q2", "target_x", "target_y", "radius",
]
#: one row per run: its final evaluation and training cost
EVAL_RUNS = EVAL_DIR / "runs.csv"
EVAL_RUN_COLUMNS = RUN_COLUMNS + [
    "n_reaches", "fraction_success", "ttt_median", "ttt_q25", "ttt_q75", "mean_return",
    "trained",  # >= 1 target acquired in this evaluation (the paper's "successfully trained")
    "train_steps", "train_wall_s", "train_cpu_s", "train_peak_rss_mb", "mcap",  # mcap: log path
    "backend",  # training backend of the run: sb3 | batched
    # the training process that trained this run: the run alone (sb3) or the whole batch of
    # seeds_per_process seeds (batched, whose train_* columns are this seed's share of it)
    "seeds_per_process", "process_wall_s", "process_cpu_s", "process_peak_rss_mb",
]
#: the columns of a run's own ``learning_curve.csv``, in order: one row per evaluation point
#: (``armrepro.runs.schedule.eval_points`` of the run's profile), every value finite except ...
CURVE_COLUMNS = [
    "step", "sim_minutes", "n_reaches", "fraction_success", "ttt_median", "ttt_q25", "ttt_q75",
    "mean_return", "wall_s", "cpu_s",
]
#: ... the time-to-target statistics, which are NaN exactly when no reach succeeded
CURVE_NAN_COLUMNS = ["ttt_median", "ttt_q25", "ttt_q75"]
#: one row per run x checkpoint: the learning curve written during training
EVAL_CURVES = EVAL_DIR / "curves.csv"
EVAL_CURVE_COLUMNS = RUN_COLUMNS + CURVE_COLUMNS
#: evaluation MCAP logs, one per run, under this directory (same relative path as the run)
EVAL_LOGS = EVAL_DIR / "logs"
EVAL_META = EVAL_DIR / "meta.json"  # profile, expected/missing runs, partial flag, stage wall time

# --- shrink-target --------------------------------------------------------------------------
SHRINK_DIR = OUTPUTS / "shrink_target"
#: one row per run x radius x reach
SHRINK_REACHES = SHRINK_DIR / "reaches.csv"
SHRINK_REACH_COLUMNS = RUN_COLUMNS + ["radius", "reach", "success", "time_to_target", "return"]
#: one row per run x radius
SHRINK_RUNS = SHRINK_DIR / "runs.csv"
SHRINK_RUN_COLUMNS = RUN_COLUMNS + ["radius", "n_reaches", "fraction_success", "ttt_median",
                                    "ttt_q25", "ttt_q75"]
SHRINK_META = SHRINK_DIR / "meta.json"

# --- coactivation ---------------------------------------------------------------------------
COACT_DIR = OUTPUTS / "coactivation"
#: commanded excitations (the action) of controllers with > 90 % final success, per muscle:
#: one row per condition x strength x muscle x histogram bin (20 bins of width 0.05 on [0, 1])
COACT_HIST = COACT_DIR / "activation_hist.csv"
COACT_HIST_COLUMNS = ["algo", "her", "strength", "condition", "muscle", "bin_lo", "bin_hi", "count",
                      "fraction"]
#: one row per condition x strength x muscle (and muscle == "all"): fraction of commands < 5 %,
#: > 95 %, and either
COACT_EXTREMES = COACT_DIR / "extremes.csv"
COACT_EXTREME_COLUMNS = ["algo", "her", "strength", "condition", "muscle", "n_commands",
                         "frac_below", "frac_above", "frac_extreme"]
#: one row per condition x strength x number of muscles active (> 10 %) at a time step (0..6)
COACT_NACTIVE = COACT_DIR / "n_active.csv"
COACT_NACTIVE_COLUMNS = ["algo", "her", "strength", "condition", "n_active", "count", "fraction"]
#: which runs were included (success > 90 %)
COACT_RUNS = COACT_DIR / "runs.csv"
#: the same two tables over the movement only (an evaluation reading): steps of a successful reach up to
#: its time to target (the hand reaching the target), every step of a failed one
COACT_EXTREMES_MOVE = COACT_DIR / "extremes_movement.csv"
COACT_NACTIVE_MOVE = COACT_DIR / "n_active_movement.csv"
COACT_META = COACT_DIR / "meta.json"

# --- behaviour (failure modes, paper section IV.A) -------------------------------------------
BEHAV_DIR = OUTPUTS / "behaviour"
#: one row per run: what its final evaluation does (armrepro.analysis.behaviour: label and measures)
BEHAV_RUNS = BEHAV_DIR / "runs.csv"
BEHAV_RUN_COLUMNS = RUN_COLUMNS + [
    "fraction_success", "label", "path_per_reach", "stop_share", "mean_excitation", "saturated_share",
    "final_q1_deg", "final_q2_deg",
]
#: one row per condition x strength x label: how many runs behave so
BEHAV_COUNTS = BEHAV_DIR / "counts.csv"
BEHAV_COUNT_COLUMNS = ["algo", "her", "strength", "condition", "label", "n_runs", "fraction"]
BEHAV_META = BEHAV_DIR / "meta.json"

# --- extra_training stage (paper §IV.A: borderline and failed controllers trained on) ---------
EXTRA_DIR = OUTPUTS / "extra_training"
#: one row per controller trained on: its class before, its final success before and after
EXTRA_RUNS = EXTRA_DIR / "runs.csv"
EXTRA_RUN_COLUMNS = RUN_COLUMNS + ["class", "steps_before", "steps", "fraction_success_before", "fraction_success",
                                   "ttt_median_before", "ttt_median", "extra_wall_s"]
EXTRA_META = EXTRA_DIR / "meta.json"
#: the columns the report reads (claims: "borderline -> nearly 100 %", "failed -> no improvement")
EXTRA_RUN_REPORT_COLUMNS = ["class", "fraction_success_before", "fraction_success"]

# --- robustness (how robust is "trained"?) -------------------------------------------------
ROBUST_DIR = OUTPUTS / "robustness"
#: one row per run x independent target sequence (armrepro.stages.robustness.sequence_seed) of the
#: final controller: successes, trained (>= 1), reaches that started with the hand in the target,
#: successes at t = 0 (time to target 0: started inside and stayed) and trained without those
ROBUST_SEQUENCES = ROBUST_DIR / "sequences.csv"
ROBUST_SEQUENCE_COLUMNS = RUN_COLUMNS + [
    "sequence", "sequence_seed", "n_reaches", "fraction_success", "n_success", "trained", "n_start_inside",
    "n_success_from_inside", "trained_excluding_inside",
]
#: one row per condition x strength: trained in the single main evaluation (single_*; source:
#: evaluate stage or learning curve), the trained fraction over sequences (mean, min, max, 2.5 and
#: 97.5 percentiles), the same without successes at t = 0, runs trained in every / no sequence, and
#: the main evaluation's trained runs whose only successes were at t = 0 (NaN without eval/reaches.csv)
ROBUST_CELLS = ROBUST_DIR / "cells.csv"
ROBUST_CELL_COLUMNS = ["algo", "her", "strength", "condition", "n_runs", "n_sequences", "single_trained",
                       "single_source"] + [
    f"{p}_{s}" for p in ("trained_fraction", "trained_fraction_excl_inside")
    for s in ("mean", "min", "max", "p025", "p975")] + [
    "n_runs_always_trained", "n_runs_never_trained", "single_trained_only_at_start", "single_share_only_at_start",
]
ROBUST_META = ROBUST_DIR / "meta.json"

# --- backend comparison (issue 6) ----------------------------------------------------------
#: the reference runs (the same conditions trained with the other backend) live in
#: ``outputs/runs/<profile>-reference``; ``reference.json`` there records what was asked for
REFERENCE_SUFFIX = "-reference"
REFERENCE_REQUEST = "reference.json"
COMPARE_DIR = OUTPUTS / "backend_compare"
#: one row per reference run: its final evaluation (the columns of EVAL_RUNS)
COMPARE_RUNS = COMPARE_DIR / "runs.csv"
#: one row per reference run x checkpoint: its learning curve (the columns of EVAL_CURVES)
COMPARE_CURVES = COMPARE_DIR / "curves.csv"
COMPARE_LOGS = COMPARE_DIR / "logs"
COMPARE_META = COMPARE_DIR / "meta.json"

# --- report ---------------------------------------------------------------------------------
REPORT = OUTPUTS / "report.md"
FIGURES = OUTPUTS / "figures"


def write_published(dst: Path, data: bytes, gzip_above: int, max_bytes: int) -> str | None:
    """Write a table's bytes to ``dst`` as results are committed; None, or why it was left out (its size in MB).

    A CSV larger than ``gzip_above`` bytes is written gzipped (``<name>.csv.gz``, byte-identical for identical
    content: no timestamp), which the report reads as the CSV; a table still above ``max_bytes`` is not written.
    """
    how = ""
    if dst.suffix == ".csv" and len(data) > gzip_above:
        data, how, dst = gzip.compress(data, compresslevel=9, mtime=0), " gzipped", dst.with_name(dst.name + ".gz")
    if len(data) > max_bytes:
        return f"{len(data) / 2**20:.1f} MB{how}"
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_bytes(data)
    return None
