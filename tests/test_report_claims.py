"""The claims rules added for issue 10 (learning curves, coactivation shape, failure modes, extra
training) and Fig 1, each on crafted tables: agrees, differs and n/a."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import make_outputs
from scipy import stats as st

from armrepro.analysis import behaviour
from armrepro.arm import ArmParams
from armrepro.publish import tables
from armrepro.report import claims, model_figure, stats
from armrepro.report.inputs import ReportInputs, load, under

AGREES, DIFFERS, NA = claims.AGREES, claims.DIFFERS, claims.NA
ALGO = {"DDPG": ("ddpg", False), "DDPG-HER": ("ddpg", True), "TD3": ("td3", False), "TD3-HER": ("td3", True)}
MINUTES = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0]


def inputs(**frames: pd.DataFrame) -> ReportInputs:
    """ReportInputs with the given tables and empty ones (with their columns) for the rest."""
    empty = {"eval_runs": tables.EVAL_RUN_COLUMNS, "eval_curves": tables.EVAL_CURVE_COLUMNS,
             "shrink_runs": tables.SHRINK_RUN_COLUMNS, "coact_hist": tables.COACT_HIST_COLUMNS,
             "coact_extremes": tables.COACT_EXTREME_COLUMNS, "coact_nactive": tables.COACT_NACTIVE_COLUMNS}
    base = {k: pd.DataFrame(columns=c) for k, c in empty.items()}
    return ReportInputs(outputs=Path("."), **{**base, **frames})


def curves(rows: list[tuple[str, float, int, float, float, float]]) -> pd.DataFrame:
    """Learning-curve rows (condition, strength, seed, sim_minutes, fraction_success, ttt_median)."""
    out = []
    for c, s, seed, m, f, t in rows:
        algo, her = ALGO[c]
        out.append({"algo": algo, "her": her, "strength": s, "seed": seed, "condition": c, "sim_minutes": m,
                    "step": round(m * 3000), "fraction_success": f, "ttt_median": t})
    return pd.DataFrame(out)


def one(found: list[claims.Claim], text: str) -> claims.Claim:
    hits = [c for c in found if text in c.claim]
    assert len(hits) == 1, [c.claim for c in found]
    return hits[0]


# --- DDPG without HER early in training ---------------------------------------------------------------
def early(ddpg_success_at_5: list[float], minutes: tuple[float, ...] = (0.0, 5.0)) -> ReportInputs:
    rows = []
    for seed, f5 in enumerate(ddpg_success_at_5):
        for m in minutes:
            rows.append(("DDPG", 1.0, seed, m, f5 if m == 5.0 else 0.0, math.nan))
            rows.append(("TD3-HER", 1.0, seed, m, 0.1, 0.0))
    return inputs(eval_curves=curves(rows))


def test_ddpg_acquires_nothing_early() -> None:
    ok = one(claims._early_ddpg_claims(early([0.0] * 10)), "(100 %)")
    assert ok.verdict == AGREES and "0/10 at 0 min, 0/10 at 5 min" in ok.ours
    assert "other conditions: 20/20" in ok.ours
    assert one(claims._early_ddpg_claims(early([0.0] * 9 + [0.05])), "(100 %)").verdict == AGREES  # 1/10 allowed
    assert one(claims._early_ddpg_claims(early([0.0] * 8 + [0.05] * 2)), "(100 %)").verdict == DIFFERS
    late = one(claims._early_ddpg_claims(early([0.0] * 10, minutes=(10.0, 15.0))), "(100 %)")
    assert late.verdict == NA
    # no 50 % curve: the study has no 50 % runs, so there is no 50 % claim (strengths are the study's own)
    assert [c.claim for c in claims._early_ddpg_claims(early([0.0] * 10))] == [
        "DDPG without HER acquires no target early in training (100 %)"]


def slowest(ddpg_ttt: float) -> ReportInputs:
    rows = [(c, 1.0, seed, m, 0.5, ddpg_ttt if c == "DDPG" else 0.3 + 0.01 * i)
            for i, c in enumerate(ALGO) for seed in range(3) for m in (10.0, 20.0, 30.0)]
    return inputs(eval_curves=curves(rows))


def test_ddpg_has_the_highest_time_to_target() -> None:
    ok = claims._ddpg_slowest_claim(slowest(0.6))
    assert ok.verdict == AGREES and "higher than TD3-HER at 3/3" in ok.ours
    assert claims._ddpg_slowest_claim(slowest(0.2)).verdict == DIFFERS
    assert claims._ddpg_slowest_claim(slowest(math.nan)).verdict == NA


# --- time to target from ~0 s to ~0.3 s ----------------------------------------------------------------
def rise(first: float, last: float) -> ReportInputs:
    rows = [(c, 1.0, seed, m, 0.5, first if m == 0.0 else last) for c in ALGO for seed in range(3)
            for m in (0.0, 15.0, 30.0)]
    return inputs(eval_curves=curves(rows))


def test_time_to_target_rises_from_0_to_0_3_s() -> None:
    ok = one(claims._ttt_rise_claims(rise(0.02, 0.31)), "(100 %)")
    assert ok.verdict == AGREES and "0.02 s" in ok.ours and "0.31 s" in ok.ours
    assert one(claims._ttt_rise_claims(rise(0.3, 0.31)), "(100 %)").verdict == DIFFERS  # no rise
    assert one(claims._ttt_rise_claims(rise(0.02, 0.6)), "(100 %)").verdict == DIFFERS  # ends slow
    assert one(claims._ttt_rise_claims(rise(math.nan, 0.31)), "(100 %)").verdict == NA  # nothing at the start
    assert not [c for c in claims._ttt_rise_claims(rise(0.02, 0.31)) if "(50 %)" in c.claim]  # no 50 % runs


# --- plateaus: 50 % later than 100 %, and "20-25 minutes" ---------------------------------------------------
def ramp(plateau: float, minutes: list[float]) -> list[float]:
    """A success curve that rises linearly to 1.0 at ``plateau`` minutes and stays there."""
    return [min(1.0, m / plateau) for m in minutes]


def plateaus(p100: float, p50: float, minutes: list[float] = MINUTES) -> ReportInputs:
    rows = []
    for c in ("DDPG-HER", "TD3-HER"):
        for s, p in ((1.0, p100), (0.5, p50)):
            for seed in range(6):
                jitter = 0.02 * (seed % 3)
                rows += [(c, s, seed, m, max(0.0, f - jitter * (f < 1)), 0.3)
                         for m, f in zip(minutes, ramp(p, minutes))]
    return inputs(eval_curves=curves(rows))


def test_weaker_arm_plateaus_later() -> None:
    found = claims._later_plateau_claims(plateaus(20.0, 30.0))
    ok = one(found, "(TD3-HER)")
    assert ok.verdict == AGREES and "100 %: 20.0 min, 50 %: 30.0 min" in ok.ours
    assert "minus 100 %: 10.0 min [" in ok.ours  # the bootstrap interval is printed
    assert one(claims._later_plateau_claims(plateaus(30.0, 20.0)), "(TD3-HER)").verdict == DIFFERS
    assert one(claims._later_plateau_claims(plateaus(20.0, 20.0)), "(DDPG-HER)").verdict == DIFFERS  # not later
    short = one(claims._later_plateau_claims(plateaus(10.0, 15.0, MINUTES[:4])), "(TD3-HER)")
    assert short.verdict == NA and "shorter than the paper's plateau" in short.ours
    flat = plateaus(20.0, 30.0)
    flat.eval_curves["fraction_success"] = 0.0
    assert one(claims._later_plateau_claims(flat), "(TD3-HER)").verdict == NA


def test_a_new_controller_trains_in_20_to_25_minutes() -> None:
    ok = claims._retrain_claim(plateaus(20.0, 25.0))
    assert ok.verdict == AGREES and "median plateau 22.5 simulated min" in ok.ours
    assert claims._retrain_claim(plateaus(5.0, 5.0)).verdict == DIFFERS
    assert claims._retrain_claim(plateaus(10.0, 15.0, MINUTES[:4])).verdict == NA  # trained 15 min < 25


def test_plateau_shift_interval_covers_the_shift() -> None:
    t = np.array(MINUTES)
    a = np.array([ramp(10.0, MINUTES)] * 8)
    b = np.array([ramp(25.0, MINUTES)] * 8)
    assert stats.plateau_shift_interval(t, a, b) == (15.0, 15.0)  # identical runs: no spread
    rng = np.random.default_rng(3)
    v = rng.uniform(size=(200, 8))
    v[rng.uniform(size=v.shape) < 0.2] = np.nan
    got = stats._plateau_rows(t, v, 0.95)
    want = np.array([stats.plateau_time(t, row) for row in v])
    np.testing.assert_array_equal(got, want)
    assert all(math.isnan(x) for x in stats.plateau_shift_interval(t, a[:0], b))
    assert all(math.isnan(x) for x in stats.plateau_shift_interval(t, a * 0, b))  # a curve ending at 0


# --- activation and coactivation distributions ---------------------------------------------------------
def coact(nactive: dict[tuple[str, float], list[int]], hist_skew: float = 0.0) -> ReportInputs:
    hist, nact = [], []
    for (c, s), counts in nactive.items():
        algo, her = ALGO[c]
        g = {"algo": algo, "her": her, "strength": s, "condition": c}
        for n, k in enumerate(counts):
            nact.append({**g, "n_active": n, "count": k, "fraction": k / sum(counts)})
        shape = np.r_[50, np.full(18, 2), 40].astype(float)
        if c == "TD3-HER" and s == 0.5:
            shape = np.roll(shape, int(hist_skew))
        for m in model_figure.MUSCLE_NAMES:
            for b, k in enumerate(shape):
                hist.append({**g, "muscle": m, "bin_lo": b * 0.05, "bin_hi": (b + 1) * 0.05, "count": k,
                             "fraction": k / shape.sum()})
    return inputs(coact_hist=pd.DataFrame(hist), coact_nactive=pd.DataFrame(nact))


LEFT = [2, 3, 7, 50, 25, 10, 3]  # long tail towards 0: negative skewness
RIGHT = [0, 0, 5, 50, 25, 12, 8]


def test_distributions_similar_and_left_skewed() -> None:
    groups = {(c, s): LEFT for c in ("DDPG-HER", "TD3-HER") for s in (1.0, 0.5)}
    found = claims._similar_claims(coact(groups))
    assert [c.verdict for c in found] == [AGREES, AGREES, AGREES]
    assert "largest total variation distance 0.00" in found[0].ours
    moved = claims._similar_claims(coact(groups, hist_skew=10))  # TD3-HER 50 %: mass moved by half the range
    act = one(moved, "commanded activation")
    assert act.verdict == DIFFERS and "TD3-HER 50 %" in act.ours
    other = dict(groups)
    other[("TD3-HER", 0.5)] = [60, 30, 7, 2, 1, 0, 0]
    assert one(claims._similar_claims(coact(other)), "coactivation distributions").verdict == DIFFERS
    right = {k: RIGHT for k in groups}
    assert one(claims._similar_claims(coact(right)), "left-skewed").verdict == DIFFERS
    mixed = dict(groups)
    mixed[("DDPG-HER", 1.0)] = RIGHT
    assert one(claims._similar_claims(coact(mixed)), "left-skewed").verdict == DIFFERS  # every group must be
    single = claims._similar_claims(coact({("TD3-HER", 1.0): LEFT}))
    assert [c.verdict for c in single] == [NA, NA, AGREES]  # nothing to compare, one skewness
    assert [c.verdict for c in claims._similar_claims(inputs())] == [NA, NA, NA]


def test_skewness_and_total_variation_hand_computed() -> None:
    x = np.repeat(np.arange(7), LEFT)
    assert stats.weighted_skewness(np.arange(7), LEFT) == pytest.approx(float(st.skew(x)), abs=1e-12)
    assert stats.weighted_skewness(np.arange(7), LEFT) < 0 < stats.weighted_skewness(np.arange(7), RIGHT)
    assert math.isnan(stats.weighted_skewness([3, 3], [5, 5])) and math.isnan(stats.weighted_skewness([1], [0]))
    assert stats.total_variation([1, 1, 0], [0, 1, 1]) == pytest.approx(0.5)
    assert stats.total_variation([2, 2], [1, 1]) == 0.0
    assert math.isnan(stats.total_variation([0, 0], [1, 1])) and math.isnan(stats.total_variation([1], [1, 1]))


# --- failure modes (behaviour stage) --------------------------------------------------------------------
def behaviours(rows: list[tuple[float, str, float]]) -> ReportInputs:
    """Behaviour rows (fraction_success, label, mean_excitation)."""
    df = pd.DataFrame([{"algo": "td3", "her": False, "strength": 1.0, "seed": i, "condition": "TD3",
                        "fraction_success": f, "label": lab, "path_per_reach": 0.0, "stop_share": 1.0,
                        "mean_excitation": e, "final_q1_deg": 140.0, "final_q2_deg": 0.0}
                       for i, (f, lab, e) in enumerate(rows)], columns=tables.BEHAV_RUN_COLUMNS)
    return inputs(behav_runs=df)


def test_failure_modes() -> None:
    parked, moving, still = behaviour.PARKED, behaviour.MISSING, behaviour.MOTIONLESS
    found = claims._behaviour_claims(behaviours([(0.0, parked, 0.01)] * 3 + [(0.0, still, 0.02)]
                                                + [(0.3, moving, 0.4)] * 2 + [(1.0, behaviour.REACHING, 0.4)]))
    assert [c.verdict for c in found] == [AGREES, AGREES, AGREES]
    assert "3/4 = 0.75" in found[0].ours and "2/2" in found[2].ours
    assert "not measured" in found[2].rule
    found = claims._behaviour_claims(behaviours([(0.0, still, 0.3)] * 2 + [(0.0, parked, 0.3)] * 2
                                                + [(0.3, still, 0.0)]))
    assert [c.verdict for c in found] == [DIFFERS, DIFFERS, DIFFERS]  # half is not "tended to"
    assert [c.verdict for c in claims._behaviour_claims(behaviours([(1.0, behaviour.REACHING, 0.4)]))] == [NA] * 3
    assert [c.verdict for c in claims._behaviour_claims(inputs())] == [NA] * 3  # stage not run
    assert "saturated" not in found[1].ours  # behaviour tables without the column: the share is not invented


def test_failed_controllers_report_their_share_of_saturated_commands() -> None:
    inp = behaviours([(0.0, behaviour.PARKED, 0.49)] * 3 + [(0.5, behaviour.MISSING, 0.3)])
    inp.behav_runs["saturated_share"] = [0.98, 0.97, 0.99, 0.1]  # the last one acquired targets: not counted
    close_to_0 = claims._behaviour_claims(inp)[1]
    assert close_to_0.verdict == DIFFERS  # saturated at 0 and 1, not "close to 0"
    assert "saturated commands (below 5% or above 95%): median share 0.98" in close_to_0.ours


# --- extra training (the hook) --------------------------------------------------------------------------
def extra(rows: list[tuple[str, float, float]]) -> ReportInputs:
    return inputs(extra_runs=pd.DataFrame(rows, columns=tables.EXTRA_RUN_REPORT_COLUMNS))


def test_extra_training_outcomes() -> None:
    ok = claims._extra_training_claims(extra([("borderline", 0.4, 0.97), ("borderline", 0.6, 0.95),
                                              ("failed", 0.0, 0.0), ("failed", 0.0, 0.02)]))
    assert [c.verdict for c in ok] == [AGREES, AGREES] and "0.50 -> 0.96" in ok[0].ours
    bad = claims._extra_training_claims(extra([("borderline", 0.4, 0.6), ("failed", 0.0, 0.8)]))
    assert [c.verdict for c in bad] == [DIFFERS, DIFFERS]
    only = claims._extra_training_claims(extra([("failed", 0.0, 0.0)]))
    assert [c.verdict for c in only] == [NA, AGREES]
    assert [c.verdict for c in claims._extra_training_claims(inputs())] == [NA, NA]


def test_extra_training_failed_claim_takes_the_controllers_that_did_not_move() -> None:
    """§IV.A speaks of failed controllers "that did not produce movement": the behaviour label decides."""
    coords = {"algo": ["td3"] * 3, "her": [False] * 3, "strength": [1.0] * 3, "seed": [0, 1, 2]}
    ex = pd.DataFrame({**coords, "class": ["failed"] * 3, "fraction_success_before": [0.0] * 3,
                       "fraction_success": [0.0, 0.01, 0.7]})
    labels = [behaviour.PARKED, behaviour.MOTIONLESS, behaviour.MISSING]
    beh = pd.DataFrame({**coords, "label": labels, "fraction_success": [0.0] * 3})
    assert list(claims.still_before(ex, beh)) == [True, True, False]
    with_beh = claims._extra_training_claims(inputs(extra_runs=ex, behav_runs=beh))[1]
    assert with_beh.verdict == AGREES  # the moving seed 2 that improved to 0.7 is not "no movement"
    assert "still (parked or motionless)" in with_beh.ours and "2 controllers" not in with_beh.ours
    assert "failed but moving before: median gain 0.70 (1 controllers)" in with_beh.ours
    # without the behaviour table every failed controller counts, and the median gain is 0.01
    assert claims._extra_training_claims(inputs(extra_runs=ex))[1].verdict == AGREES
    beh_all_moving = beh.assign(label=[behaviour.MISSING] * 3)
    ex_up = ex.assign(fraction_success=[0.5, 0.6, 0.7])
    assert claims._extra_training_claims(inputs(extra_runs=ex_up, behav_runs=beh_all_moving))[1].verdict == NA
    assert claims._extra_training_claims(inputs(extra_runs=ex_up))[1].verdict == DIFFERS
    # a run the behaviour table lacks: unknown, so the claim falls back to every failed controller
    assert claims.still_before(ex, beh.iloc[:2]).isna().tolist() == [False, False, True]
    assert claims._extra_training_claims(inputs(extra_runs=ex_up, behav_runs=beh.iloc[:2]))[1].verdict == DIFFERS


def test_extra_training_section_counts_the_still_controllers() -> None:
    from armrepro.report import document

    coords = {"algo": ["td3"] * 3, "her": [False] * 3, "strength": [1.0] * 3, "seed": [0, 1, 2],
              "condition": ["TD3"] * 3}
    ex = pd.DataFrame({**coords, "class": ["failed"] * 3, "fraction_success_before": [0.0] * 3,
                       "fraction_success": [0.0, 0.01, 0.95]})
    beh = pd.DataFrame({**coords, "label": [behaviour.PARKED, behaviour.MISSING, behaviour.MOTIONLESS],
                        "fraction_success": [0.0] * 3})
    def row(lines: list[str]) -> list[str]:
        found = next(x for x in "\n".join(lines).splitlines() if x.startswith("| TD3"))
        return [c.strip() for c in found.strip("|").split("|")]

    assert row(document._extra(inputs(extra_runs=ex, behav_runs=beh))) == [
        "TD3", "100 %", "failed", "3", "2", "0.00", "0.01", "1", "2"]
    assert row(document._extra(inputs(extra_runs=ex)))[4] == "n/a"


def test_extra_training_table_is_read_when_present(tmp_path: Path) -> None:
    root = make_outputs(tmp_path / "o", logs=0)
    assert load(root).extra_runs.empty
    path = under(tables.EXTRA_RUNS, root)
    path.parent.mkdir(parents=True)
    pd.DataFrame({"seed": [1, 2], "class": ["borderline", "failed"], "fraction_success_before": [0.5, 0.0],
                  "fraction_success": [0.99, 0.0]}).to_csv(path, index=False)
    found = claims.evaluate_claims(load(root))
    assert one(found, "borderline controllers reach").verdict == AGREES
    assert one(found, "failed controllers do not improve").verdict == AGREES


# --- Fig 1 ---------------------------------------------------------------------------------------------
def offset(p: np.ndarray, origin: np.ndarray, u: np.ndarray) -> float:
    """Signed distance [m] of point p from the line through origin along u (+ = counter-clockwise side)."""
    d = p - origin
    return float(u[0] * d[1] - u[1] * d[0])


def test_muscle_lines_are_offset_by_their_moment_arms() -> None:
    arm = ArmParams()
    q = model_figure.posture(arm)
    sk = model_figure.skeleton(arm, q)
    _, u1, u2 = sk.directions
    r = arm.moment_arm_matrix
    for i in range(6):
        p = model_figure.muscle_path(arm, i, q)
        last = 1 if r[i, 1] != 0 else 0
        joint = (sk.shoulder, sk.elbow)[last]
        assert offset(p[-1], joint, (u1, u2)[last]) == pytest.approx(r[i, last], abs=1e-12)
        near = np.linalg.norm(p - joint, axis=1).min()  # the line passes the joint at |r| (or the miter)
        assert near >= abs(r[i, last]) - 1e-12
    assert np.linalg.norm(model_figure.muscle_path(arm, 1, q)[1:-1], axis=1) == pytest.approx(0.04)  # PD's arc
    moved = dataclasses.replace(arm, moment_arms=((0.06, 0.0), *arm.moment_arms[1:]))
    p = model_figure.muscle_path(moved, 0, q)
    assert offset(p[-1], sk.shoulder, u1) == pytest.approx(0.06)
    none = dataclasses.replace(arm, moment_arms=((0.0, 0.0), *arm.moment_arms[1:]))
    assert model_figure.muscle_path(none, 0, q).shape == (0, 2)


def test_muscle_table_follows_the_parameters(tmp_path: Path) -> None:
    arm = ArmParams()
    rows = model_figure.muscle_rows(arm)
    assert [r[1] for r in rows] == ["AD", "PD", "BRA", "TRIsh", "BIC", "TRIl"]
    assert rows[0][3:] == ["+0.040", "0 (not crossed)", f"{arm.f_max[0]:.0f}", "monoarticular: shoulder flexor"]
    assert rows[3][6] == "monoarticular: elbow extensor" and rows[4][6] == "biarticular: flexes both"
    assert rows[5][6] == "biarticular: extends both"
    assert model_figure.role(0.02, -0.01) == "biarticular: shoulder flexor, elbow extensor"
    assert ArmParams(strength=0.5).f_max == arm.f_max  # the table shows strength 1 either way
    changed = dataclasses.replace(arm, f_max=(900.0, *arm.f_max[1:]),
                                  moment_arms=((0.05, 0.0), *arm.moment_arms[1:]))
    assert model_figure.muscle_rows(changed)[0][3:6] == ["+0.050", "0 (not crossed)", "900"]
    a = model_figure.arm_model(arm, tmp_path / "a.png")
    b = model_figure.arm_model(changed, tmp_path / "b.png")
    again = model_figure.arm_model(arm, tmp_path / "c.png")
    assert a.read_bytes() == again.read_bytes() != b.read_bytes()
