"""Backend comparison: its statistics on hand-checkable data and the report section it yields."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
from helpers import build, make_outputs, section

from armrepro.publish import tables
from armrepro.report import backends, stats
from armrepro.report.inputs import under
from armrepro.stages.train_reference import sweep_command

HEADING = "## Training backends compared"


def test_hodges_lehmann_and_holm_hand_computed() -> None:
    # pairwise differences of [1, 2, 3] - [0, 0]: 1, 1, 2, 2, 3, 3 -> median 2
    assert stats.hodges_lehmann([1, 2, 3], [0, 0]) == 2.0
    assert stats.hodges_lehmann([1, np.nan], [0.5]) == 0.5
    assert math.isnan(stats.hodges_lehmann([], [1.0]))
    # Holm: sorted 0.01, 0.03, 0.04 -> 3 x 0.01, 2 x 0.03, max(0.06, 1 x 0.04)
    np.testing.assert_allclose(stats.holm([0.01, 0.04, 0.03, np.nan])[:3], [0.03, 0.06, 0.06])
    assert math.isnan(stats.holm([0.01, np.nan])[1])
    lo, hi = stats.shift_interval([0.9, 1.0, 1.0, 0.95], [0.9, 1.0, 1.0, 0.95])
    assert lo <= 0.0 <= hi
    # [1, 2] vs [0, 1]: the shift of a resample ranges over [0, 2]; both extremes (x = [1, 1] with
    # y = [1, 1], and x = [2, 2] with y = [0, 0]) have probability 1/16 > 2.5 %, so the interval is (0, 2)
    assert stats.shift_interval([1, 2], [0, 1]) == (0.0, 2.0)


def test_shift_interval_equals_a_bootstrap_loop() -> None:
    """The vectorised bootstrap against a loop that draws the same resamples one at a time."""
    a, b = [0.1, 0.5, 0.9, 0.7, np.nan], [0.2, 0.3, 0.35]
    x, y = np.array([0.1, 0.5, 0.9, 0.7]), np.array(b)
    rng = np.random.default_rng(3)
    ix = rng.integers(0, x.size, size=(500, x.size))  # drawn in the same order as shift_interval does
    iy = rng.integers(0, y.size, size=(500, y.size))
    shifts = [np.median([xi - yj for xi in x[ix[i]] for yj in y[iy[i]]]) for i in range(500)]
    expected = np.percentile(shifts, [5.0, 95.0])
    got = stats.shift_interval(a, b, confidence=0.9, n_boot=500, seed=3)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)
    assert got[0] < stats.hodges_lehmann(a, b) < got[1]


def _reference(root, shift: float = 0.0, seeds: int = 5, strength: float = 1.0) -> None:
    """Reference tables = the main study's HER runs at ``strength``, success lowered by ``shift``."""
    runs = pd.read_csv(under(tables.EVAL_RUNS, root))
    curves = pd.read_csv(under(tables.EVAL_CURVES, root))
    pick = lambda d: d[d["her"].astype(bool) & np.isclose(d["strength"], strength) & (d["seed"] < seeds)].copy()
    r, c = pick(runs), pick(curves)
    r["fraction_success"] = (r["fraction_success"] - shift).clip(0, 1)
    c["fraction_success"] = np.where(c["step"] > 0, (c["fraction_success"] - shift).clip(0, 1), c["fraction_success"])
    r["backend"] = "sb3"
    under(tables.COMPARE_DIR, root).mkdir(parents=True, exist_ok=True)
    for path, df in ((tables.COMPARE_RUNS, r), (tables.COMPARE_CURVES, c)):
        df.to_csv(under(path, root), index=False)
    under(tables.COMPARE_META, root).write_text(json.dumps({"strength": strength, "reference_root": "ref",
                                                           "n_seeds": seeds}))


def test_section_says_not_available_without_reference(tmp_path) -> None:
    text = build(make_outputs(tmp_path)).read_text()
    assert "Not available: the backend-compare stage has not run" in section(text, HEADING)


def test_identical_reference_shows_no_difference(tmp_path) -> None:
    root = make_outputs(tmp_path)
    runs = pd.read_csv(under(tables.EVAL_RUNS, root))
    runs["backend"] = "batched"
    runs.to_csv(under(tables.EVAL_RUNS, root), index=False)
    _reference(root, shift=0.0)
    text = section(build(root).read_text(), HEADING)
    assert "backend **batched**" in text and "backend **sb3**" in text
    assert "fewer than 16 reference runs" in text  # 5 seeds per condition
    for cond in ("DDPG-HER", "TD3-HER"):
        row = next(line for line in text.splitlines() if line.startswith(f"| {cond}") and "final fraction" in line)
        assert "p = 1.000" in row and "| 0.00 [" in row  # same samples: U test p = 1, shift 0
        assert re.search(rf"\| {cond} +\| 0 of 8 ", text)
    assert (root / "figures" / "backends_learning_curves.png").is_file()
    wall = next(line for line in text.splitlines() if line.startswith("| TD3-HER") and line.rstrip().endswith("|")
                and len(line.split("|")) == 6)
    assert wall.split("|")[4].strip() == "1.0"  # the same runs on both sides: reference / main = 1


def test_shifted_reference_is_detected() -> None:
    rng = np.random.default_rng(1)
    n = 16
    def frame(success, backend):
        return pd.DataFrame({"condition": "TD3-HER", "strength": 1.0, "seed": np.arange(n),
                             "fraction_success": success, "ttt_median": rng.uniform(0.1, 0.2, n),
                             "trained": True, "backend": backend})
    main = frame(rng.uniform(0.9, 1.0, n), "batched")
    ref = frame(rng.uniform(0.4, 0.6, n), "sb3")
    curves = lambda df: pd.concat([df.assign(step=s, sim_minutes=s / 3000,
                                             fraction_success=df["fraction_success"] * (s > 0)) for s in (0, 15000, 30000)])
    cmp = backends.comparison(main, curves(main), ref, curves(ref), 1.0)
    row = cmp[cmp["metric"] == "final fraction success"].iloc[0]
    assert row["p"] < 1e-4 and 0.3 < row["shift"] < 0.6 and row["shift_lo"] > 0
    assert (row["main_n"], row["ref_n"]) == (n, n)
    tests = backends.checkpoint_tests(curves(main), curves(ref), 1.0)
    k, m, qmin = backends.curve_verdict(tests, "TD3-HER")
    assert (k, m) == (2, 3) and qmin < 1e-3  # step 0 is identical (all zero), the later two differ
    trained = cmp[cmp["metric"].str.startswith("trained")].iloc[0]
    assert trained["p"] == 1.0


def test_reference_sweep_command() -> None:
    from pathlib import Path
    cmd = sweep_command("paper", "sb3", ["ddpg", "td3"], 1.0, 16, Path("outputs/runs/paper-reference"), 2)
    assert cmd[1:] == ["-m", "armrepro", "-m", "profile=paper", "backend=sb3", "algo=ddpg,td3", "her=true",
                       "strength=1.0", "seed=range(0,16)", "out_root='outputs/runs/paper-reference'",
                       "hydra.launcher.n_jobs=2"]
    # the batched backend trains a condition's seeds in its seed=0 job
    assert "seed=0" in sweep_command("paper", "batched", ["td3"], 0.5, 16, Path("r"), 1)


def test_cost_of_batched_runs_reports_the_whole_process(tmp_path) -> None:
    root = make_outputs(tmp_path)
    runs = pd.read_csv(under(tables.EVAL_RUNS, root))
    td3her = runs["condition"] == "TD3-HER"
    runs["backend"] = np.where(td3her, "batched", "sb3")
    runs.loc[td3her, ["train_peak_rss_mb", "process_peak_rss_mb", "seeds_per_process"]] = [20.0, 700.0, 5]
    runs.loc[td3her, ["train_wall_s", "process_wall_s"]] = [60.0, 300.0]
    runs.to_csv(under(tables.EVAL_RUNS, root), index=False)
    text = build(root).read_text()
    cost = section(text, "## Training cost per run")
    row = next(line for line in cost.splitlines() if line.startswith("| 100 %") and "TD3-HER" in line)
    assert "batched" in row and "700 [700-700]" in row and "20 [20-20]" in row and "5.00 [5-5]" not in row
    sb3_row = next(line for line in cost.splitlines() if line.startswith("| 100 %") and "| DDPG " in line)
    assert "sb3" in sb3_row  # sb3 runs are their own process: process RSS = run RSS
    claim = next(line for line in section(text, "## The paper's claims").splitlines() if "peak memory" in line)
    assert "700 MB" in claim and "**agrees**" in claim  # <= 2 x 500 MB


def test_table_i_without_successes_at_start() -> None:
    from armrepro.report import results

    runs = pd.DataFrame({"condition": "DDPG", "strength": 1.0, "seed": [0, 1, 2], "trained": [True, True, False]})
    reaches = pd.DataFrame({"condition": "DDPG", "strength": 1.0, "seed": [0, 0, 1, 2],
                            "success": [True, False, True, False], "time_to_target": [0.0, np.nan, 0.24, np.nan]})
    t = results.table_i_start_sensitivity(runs, reaches)
    row = t[(t["condition"] == "DDPG") & (t["strength"] == 1.0)].iloc[0]
    # seed 0 succeeded only at t = 0 (start inside the target), seed 1 by moving
    assert (row["k"], row["k_start_only"], row["k_moving"], row["n"]) == (2, 1, 1, 3)
    assert (row["reaches_ok"], row["reaches_ok_at_start"]) == (2, 1)
