"""The paper's textual claims checked against this project's data, each with an explicit rule.

Verdicts: "agrees", "differs", or "n/a (not enough data)". Tolerances (absolute unless stated):

* final success with HER "almost 100 %": our median final success >= 0.90;
* final success without HER "about 10 %": |ours - 0.10| <= 0.10;
* final time to target "around 0.3 s": |ours - 0.3 s| <= 0.10 s;
* plateau time (first simulated minute at which the median success curve reaches 95 % of its
  final value): |ours - paper| <= 5 min (the paper's evaluation interval); n/a when our training
  is shorter than the paper's plateau time, or the final median success is 0;
* fractions of controllers trained (95 % with HER, 52 % without): the paper's value lies in our
  95 % Wilson interval;
* coactivation: mode == 3; fractions (80 % extreme commands, 50 % exactly 3, 38 % more than 3
  active muscles): |ours - paper| <= 0.10, pooled over DDPG-HER and TD3-HER at both strengths;
* shrinking targets: >= 95 % of trained HER controllers acquire a 5.0 cm target; the HER median
  success drops by <= 0.10 from 7.5 to 5.0 cm; the HER median exceeds the no-HER median at every
  radius >= 1.25 cm ("all but the smallest");
* cost (TD3-HER, the paper's most expensive algorithm; hardware differs, so a factor 2 is allowed):
  wall time scaled to the paper's 100 000 steps <= 2 x 6 min; peak memory <= 2 x 500 MB; CPU
  cores busy (CPU time / wall time) <= 2 x 0.8;
* DDPG without HER acquires no target "at the beginning of training": at every checkpoint of the
  first 5 simulated minutes (the paper's first evaluation interval; 0 and 5 min in the paper's
  protocol) at most 10 % of the DDPG runs acquire >= 1 target; n/a without such a checkpoint;
* DDPG without HER has the highest time to target (100 % force only; the paper says it for Fig 3B
  alone): for every other condition, the DDPG median time-to-target curve is higher at more than
  half of the checkpoints where both curves have a value; n/a when no checkpoint is shared;
* time to target rises from about 0 s to about 0.3 s: the median over all runs with a value
  (all conditions pooled) is within 0.10 s of 0 s at the first checkpoint and within 0.10 s of
  0.3 s at the last one;
* HER plateaus later at 50 % than at 100 % force: our plateau time (as above) at 50 % is later
  than at 100 %, per HER algorithm (the interval is a bootstrap over runs, 95 %); n/a when either
  plateau is undefined or either training is shorter than the paper's plateau time;
* "training a new controller takes only 20-25 minutes" (§IV.A; read as simulated minutes to the
  plateau, since §IV.D puts a whole 33-minute training at 6 wall minutes): the median plateau time
  of the HER conditions x forces trained for >= 25 min lies in [20 - 5, 25 + 5] min;
* failure modes (behaviour stage): of the controllers that acquired no target, more than half are
  "parked on a joint stop" (motionless near the limits of motion), and their median mean
  excitation is <= 0.05 (the paper's own "below 5 %" cut, §III.D) for "close to 0"; of those that
  acquired some but fewer than the "reaching" share of targets, more than half move (label
  "moving but missing"); whether they move *indirectly* or enter the target *near its edge* is not
  measured (the behaviour tables keep the hand path per reach, not its directness or entry point);
* activation and coactivation distributions "similar": the total variation distance (half the sum
  of absolute differences of two normalised histograms) between every two HER condition x force
  groups is <= 0.20 (activations: mean over the six muscles of the per-muscle distances; the 20
  bins of width 0.05);
* coactivation distribution "left-skewed": the sample skewness of the number of active muscles
  per time step is < 0 in every HER condition x force with data (the paper gives no value; its
  12 % below 3 vs 38 % above 3 alone does not fix the sign);
* HER against no HER (§III.A-C, §V), per algorithm x strength, on the fraction trained, the final success
  and the plateau time (armrepro.report.comparisons: Fisher, Mann-Whitney, bootstrap; Holm across the 12
  comparisons): agrees when the difference has the paper's sign (HER higher; HER's plateau earlier) with
  Holm p < 0.05; differs when it is not significant or has the other sign;
* extra training (§IV.A, the extra-training stage's table, n/a until it exists): borderline
  controllers reach a median final success >= 0.90 ("nearly 100 %"); failed controllers that
  "did not produce movement" gain at most 0.10 in median success ("did not improve"). A failed
  controller produced no movement when the behaviour stage labelled it parked on a joint stop or
  motionless in the workspace; without the behaviour table, every failed (no target) controller counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from armrepro.analysis import behaviour
from armrepro.analysis.behaviour import BehaviourRule
from armrepro.report import comparisons, paper, results, stats
from armrepro.report.conditions import of_study
from armrepro.report.inputs import ReportInputs
from armrepro.report.tables import NOT_IN_PAPER, interval, num, pct

AGREES, DIFFERS, NA = "agrees", "differs", "n/a (not enough data)"
NOT_IN_PAPER_CELL = f"{NOT_IN_PAPER} (not in the paper)"  # the paper cell of a condition the paper did not train

SUCCESS_HER_MIN = 0.90
SUCCESS_NO_HER_TOL = 0.10
TTT_TOL_S = 0.10
PLATEAU_TOL_MIN = 5.0
FRACTION_TOL = 0.10
SHRINK_ACQUIRE_MIN = 0.95
SHRINK_DROP_MAX = 0.10
COST_FACTOR = 2.0
EARLY_MINUTES = 5.0
EARLY_DDPG_MAX_SHARE = 0.10
FAILED_EXCITATION_MAX = 0.05  # = paper.EXTREME_LOW ("below 5 %")
MAJORITY = 0.5
SIMILAR_TVD_MAX = 0.20


@dataclass(frozen=True)
class Claim:
    """One row of the claims table (all strings, ready to print)."""

    claim: str
    paper: str
    ours: str
    rule: str
    verdict: str


def verdict(ok: bool | None) -> str:
    """'agrees' / 'differs' / 'n/a (not enough data)' for True / False / None."""
    return NA if ok is None else (AGREES if ok else DIFFERS)


def _within(x: float, target: float, tol: float) -> bool | None:
    return None if not math.isfinite(x) else abs(x - target) <= tol + 1e-12


# One rule per quantity, used by this table and by the "Why our numbers differ" section (report/why.py).
def fraction_inside(target: float, lo: float, hi: float) -> bool:
    """The paper's fraction lies inside our 95 % interval [lo, hi]."""
    return bool(lo - 1e-12 <= target <= hi + 1e-12)


def success_her_ok(median: float) -> bool | None:
    """Median final success with HER agrees with "almost 100 %": >= SUCCESS_HER_MIN."""
    return None if not math.isfinite(median) else median >= SUCCESS_HER_MIN - 1e-12


def success_no_her_ok(median: float) -> bool | None:
    """Median final success without HER agrees with "about 10 %": within SUCCESS_NO_HER_TOL."""
    return _within(median, paper.FINAL_SUCCESS_NO_HER.number, SUCCESS_NO_HER_TOL)


def time_to_target_ok(median_s: float) -> bool | None:
    """Median final time to target (s) agrees with "around 0.3 s": within TTT_TOL_S."""
    return _within(median_s, paper.FINAL_TIME_TO_TARGET_S.number, TTT_TOL_S)


def plateau_ok(plateau_min: float, last_min: float, target_min: float) -> bool | None:
    """Plateau time (simulated min) within PLATEAU_TOL_MIN; None without a curve, a plateau, or training as long."""
    if not math.isfinite(last_min) or not math.isfinite(plateau_min) or last_min < target_min - 1e-9:
        return None
    return abs(plateau_min - target_min) <= PLATEAU_TOL_MIN + 1e-9


def extremes_ok(fraction: float) -> bool | None:
    """Share of commands below 5 % or above 95 % within FRACTION_TOL of the paper's 80 %."""
    return _within(fraction, paper.EXTREME_FRACTION.number, FRACTION_TOL)


def mode_ok(mode: int | None) -> bool | None:
    """The pooled mode of the number of coactive muscles equals the paper's."""
    return None if mode is None else mode == paper.COACTIVATION_MODE.value


def exactly_3_ok(fraction: float) -> bool | None:
    """Share of steps with exactly 3 coactive muscles within FRACTION_TOL of the paper's."""
    return _within(fraction, paper.COACTIVATION_EXACTLY_3.number, FRACTION_TOL)


def more_than_3_ok(fraction: float) -> bool | None:
    """Share of steps with more than 3 coactive muscles within FRACTION_TOL of the paper's."""
    return _within(fraction, paper.COACTIVATION_MORE_THAN_3.number, FRACTION_TOL)


def _in_paper(ok: bool | None, studied: bool) -> bool | None:
    """A verdict only for a condition the paper trained (None, n/a, for the others)."""
    return ok if studied else None


def _final_claims(inp: ReportInputs) -> list[Claim]:
    study = of_study(inp)
    fs = results.final_summary(inp.eval_runs, inp.eval_curves, study)
    her = study.her
    out: list[Claim] = []
    low = paper.FINAL_SUCCESS_NO_HER.number
    for r in fs.itertuples(index=False):
        where = f"{r.condition}, {pct(r.strength)}"
        ours = f"{num(r.success_median)} (median of {r.n} runs)" if r.n else "no runs"
        studied = paper.studied(r.condition)
        if r.condition in her:
            out.append(Claim(f"final success with HER ({where})",
                             paper.FINAL_SUCCESS_HER.label("{:.2f}") if studied else NOT_IN_PAPER_CELL,
                             ours, f"median >= {SUCCESS_HER_MIN:.2f}",
                             verdict(_in_paper(success_her_ok(r.success_median), studied))))
        else:
            out.append(Claim(f"final success without HER ({where})",
                             paper.FINAL_SUCCESS_NO_HER.label("{:.2f}") if studied else NOT_IN_PAPER_CELL, ours,
                             f"|median - {low:.2f}| <= {SUCCESS_NO_HER_TOL:.2f}",
                             verdict(_in_paper(success_no_her_ok(r.success_median), studied))))
    for r in fs[fs["condition"].isin(her)].itertuples(index=False):
        where = f"{r.condition}, {pct(r.strength)}"
        ours = (f"{num(r.ttt_median)} s (median over the {r.n_ttt} of {r.n} runs with a value)"
                if r.n_ttt else "no run with a successful reach")
        target = paper.FINAL_TIME_TO_TARGET_S.number
        studied = paper.studied(r.condition)
        out.append(Claim(f"final time to target with HER ({where})",
                         paper.FINAL_TIME_TO_TARGET_S.label("{:.1f}") if studied else NOT_IN_PAPER_CELL, ours,
                         f"|median - {target:g} s| <= {TTT_TOL_S:.2f} s",
                         verdict(_in_paper(time_to_target_ok(r.ttt_median), studied))))
    for r in fs[fs["condition"].isin(her)].itertuples(index=False):
        pv = paper.plateau(r.condition, r.strength, True)
        if pv is None:
            out.append(Claim(f"plateau time with HER ({r.condition}, {pct(r.strength)})", NOT_IN_PAPER_CELL,
                             f"{num(r.plateau_min, 1)} min", f"|ours - paper| <= {PLATEAU_TOL_MIN:g} min",
                             verdict(None)))
            continue
        target = pv.number
        ok = plateau_ok(r.plateau_min, r.last_min, target)
        if not math.isfinite(r.last_min):
            ours = "n/a (no learning curve)"
        elif not math.isfinite(r.plateau_min):
            ours = "n/a (the median curve ends at 0)"
        elif r.last_min < target - 1e-9:
            ours = (f"{num(r.plateau_min, 1)} min (training ended at {num(r.last_min, 1)} min, before the "
                    "paper's plateau)")
        else:
            ours = f"{num(r.plateau_min, 1)} min"
        out.append(Claim(f"plateau time with HER ({r.condition}, {pct(r.strength)})", pv.label("{:g}"), ours,
                         f"|ours - paper| <= {PLATEAU_TOL_MIN:g} min; n/a if our training is shorter than "
                         "the paper's plateau time or the curve ends at 0", verdict(ok)))
    return out


def _trained_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    runs = inp.eval_runs
    study = of_study(inp)
    for label, conds, pv in (("with HER", study.her, paper.TRAINED_HER),
                             ("without HER", study.no_her, paper.TRAINED_NO_HER)):
        part = runs[runs["condition"].isin(conds)]
        k, n = int(part["trained"].sum()), int(len(part))
        lo, hi = stats.wilson_interval(k, n)
        ok = None if n == 0 else fraction_inside(pv.number, lo, hi)
        ours = f"{k}/{n} = {num(k / n)} {interval(lo, hi)}" if n else "no runs"
        out.append(Claim(f"controllers successfully trained {label} (both strengths)", pv.label("{:.2f}"),
                         ours, "paper value inside our 95 % Wilson CI", verdict(ok)))
    return out


def _coactivation_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    co = results.coactivation_pooled(inp.coact_extremes, inp.coact_nactive)
    ef, e3, m3 = paper.EXTREME_FRACTION, paper.COACTIVATION_EXACTLY_3, paper.COACTIVATION_MORE_THAN_3
    out.append(Claim("commands below 5 % or above 95 % (HER, pooled)", paper.EXTREME_FRACTION.label("{:.2f}"),
                     f"{num(co.extreme_fraction)} of {co.n_commands} commands" if co.n_commands
                     else "no controller passed the > 90 % rule",
                     f"|ours - {ef.number:.2f}| <= {FRACTION_TOL:.2f}", verdict(extremes_ok(co.extreme_fraction))))
    h = results.her_only(inp.coact_nactive)
    modes = []
    for (c, s), g in h.groupby(["condition", "strength"], sort=True):
        if g["count"].sum() > 0:
            top = g.sort_values(["count", "n_active"], ascending=[False, True]).iloc[0]
            modes.append(f"{c} {pct(s)}: {int(top['n_active'])}")
    out.append(Claim("mode of the number of coactive muscles (> 10 %)", paper.COACTIVATION_MODE.label("{:d}"),
                     (f"{co.mode} (pooled; " + ", ".join(modes) + ")") if co.mode is not None else "no data",
                     f"pooled mode == {paper.COACTIVATION_MODE.value}", verdict(mode_ok(co.mode))))
    have = co.mode is not None
    out.append(Claim("time steps with exactly 3 coactive muscles",
                     paper.COACTIVATION_EXACTLY_3.label("{:.2f}"), num(co.exactly_3) if have else "no data",
                     f"|ours - {e3.number:.2f}| <= {FRACTION_TOL:.2f}", verdict(exactly_3_ok(co.exactly_3))))
    out.append(Claim("time steps with more than 3 coactive muscles",
                     paper.COACTIVATION_MORE_THAN_3.label("{:.2f}"), num(co.more_than_3) if have else "no data",
                     f"|ours - {m3.number:.2f}| <= {FRACTION_TOL:.2f}", verdict(more_than_3_ok(co.more_than_3))))
    return out


def _shrink_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    sh = inp.shrink_runs
    r_train, r_next = (r / 100.0 for r in paper.TARGET_RADII_CM[:2])  # 7.5 and 5.0 cm [m]
    r_min_checked = paper.TARGET_RADII_CM[-2] / 100.0  # "all but the smallest": >= 1.25 cm [m]
    keys = ["algo", "her", "strength", "seed"]
    trained = inp.eval_runs[keys + ["trained"]]
    merged = sh.merge(trained, on=keys, how="left")
    summ = results.shrink_summary(sh)
    study = of_study(inp)
    for s in study.strongest_first:
        her = merged[merged["condition"].isin(study.her) & np.isclose(merged["strength"], s)
                     & merged["trained"].eq(True) & np.isclose(merged["radius"], r_next)]
        n = len(her)
        k = int((her["fraction_success"].astype(float) > 0).sum())
        ok = None if n == 0 else k / n >= SHRINK_ACQUIRE_MIN - 1e-12
        out.append(Claim(f"trained HER controllers acquire 5.0 cm targets ({pct(s)})",
                         paper.HER_ACQUIRE_5CM.label("{:.2f}"), f"{k}/{n}" if n else "no data",
                         f">= {SHRINK_ACQUIRE_MIN:.2f} of them acquire >= 1 target", verdict(ok)))

        def med(conds: tuple[str, ...], radius: float) -> float:
            rows = sh[sh["condition"].isin(conds) & np.isclose(sh["strength"], s)
                      & np.isclose(sh["radius"], radius)]
            return stats.quartiles(rows["fraction_success"].to_numpy(float))[1]

        m75, m50 = med(study.her, r_train), med(study.her, r_next)
        drop = m75 - m50
        out.append(Claim(f"HER success from 7.5 to 5.0 cm ({pct(s)})", paper.LITTLE_DECREASE_5CM.label(),
                         f"{num(m75)} -> {num(m50)} (drop {num(drop)})" if math.isfinite(drop) else "no data",
                         f"median drop <= {SHRINK_DROP_MAX:.2f}",
                         verdict(None if not math.isfinite(drop) else drop <= SHRINK_DROP_MAX + 1e-12)))
        at_s = summ.loc[np.isclose(summ["strength"], s), "radius"]
        radii = sorted({float(r) for r in at_s if r >= r_min_checked - 1e-9}, reverse=True)
        wins, checked = [], 0
        for rad in radii:
            a, b = med(study.her, rad), med(study.no_her, rad)
            if math.isfinite(a) and math.isfinite(b):
                checked += 1
                wins.append(a > b)
        ok2 = None if checked == 0 else all(wins)
        out.append(Claim(f"HER beats no HER on small targets ({pct(s)})",
                         paper.HER_BETTER_EXCEPT_SMALLEST.label(),
                         f"HER median higher at {sum(wins)}/{checked} radii >= 1.25 cm" if checked
                         else "no data",
                         "HER median > no-HER median at every radius >= 1.25 cm", verdict(ok2)))
    return out


def _cost_claims(inp: ReportInputs) -> list[Claim]:
    c = paper.COST_CONDITION  # the condition the paper timed
    part = results.process_columns(inp.eval_runs[inp.eval_runs["condition"] == c])
    wall = stats.median_range(results.wall_per_paper_run_min(part))[0]
    rss = stats.median_range(part["process_peak_rss_mb"].to_numpy(float))[0]  # a batched process holds K seeds
    with np.errstate(divide="ignore", invalid="ignore"):
        cores_each = part["train_cpu_s"].to_numpy(float) / part["train_wall_s"].to_numpy(float)
    cores = stats.median_range(cores_each)[0]
    out = []
    for name, pv, ours, unit, digits in (
            (f"training wall time per run ({c}, scaled to 100 000 steps)", paper.TRAIN_WALL_MINUTES, wall,
             "min", 1),
            (f"peak memory of a training process ({c}; batched: one process trains all seeds of a "
             "condition)", paper.TRAIN_MEMORY_MB, rss, "MB", 0),
            (f"CPU cores busy during training ({c})", paper.TRAIN_CPU_CORES, cores, "cores", 2)):
        limit = COST_FACTOR * pv.number
        ok = None if not math.isfinite(ours) else ours <= limit + 1e-12
        out.append(Claim(name, pv.label("{:g}"), f"{num(ours, digits)} {unit} (median of {len(part)} runs)"
                         if math.isfinite(ours) else "no data", f"ours <= {COST_FACTOR:g} x paper "
                         f"(= {limit:g} {unit}; other hardware)", verdict(ok)))
    return out


def said(pv: paper.PaperValue, fmt: str = "{:g}") -> str:
    """The paper cell of a claim: its label and, when the paper's words are known, the quote."""
    return pv.label(fmt) + (f': "{pv.quote}"' if pv.quote else "")


def _share(k: int, n: int) -> str:
    lo, hi = stats.wilson_interval(k, n)
    return f"{k}/{n} = {num(k / n)} {interval(lo, hi)}" if n else "no runs"


def _early_ddpg_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    curves = inp.eval_curves.assign(sim_minutes=inp.eval_curves["sim_minutes"].astype(float).round(6))
    early = curves[curves["sim_minutes"] <= EARLY_MINUTES + 1e-9]
    slow = paper.NO_TARGETS_EARLY_CONDITION  # the paper's claim is about this condition
    for s in of_study(inp).strongest_first:
        ddpg = results.cell(early, slow, s)
        others = early[(early["condition"] != slow) & np.isclose(early["strength"].astype(float), s)]
        acquired = ddpg["fraction_success"].astype(float) > 0
        per = [(m, int(g.sum()), int(g.size)) for m, g in acquired.groupby(ddpg["sim_minutes"], sort=True)]
        ok = None if not per else all(k <= EARLY_DDPG_MAX_SHARE * n + 1e-9 for _, k, n in per)
        ours = (f"no checkpoint in the first {EARLY_MINUTES:g} min" if not per else
                f"{slow} runs acquiring >= 1 target: " + ", ".join(f"{k}/{n} at {m:g} min" for m, k, n in per)
                + f"; pooled {_share(int(acquired.sum()), int(acquired.size))}; other conditions: "
                + _share(int((others["fraction_success"].astype(float) > 0).sum()), len(others)))
        out.append(Claim(f"{slow} without HER acquires no target early in training ({pct(s)})",
                         said(paper.DDPG_NO_TARGETS_EARLY), ours,
                         f"at every checkpoint <= {EARLY_MINUTES:g} min, <= {EARLY_DDPG_MAX_SHARE:.2f} of the "
                         f"{slow} runs acquire >= 1 target", verdict(ok)))
    return out


def _ddpg_slowest_claim(inp: ReportInputs) -> Claim:
    s, slow = paper.HIGHEST_TTT_STRENGTH, paper.HIGHEST_TTT_CONDITION  # the paper says it for Fig 3B only
    _, tb = results.curve_bands(inp.eval_curves)
    mine = results.cell(tb, slow, s)
    mine = mine[np.isfinite(mine["median"].astype(float))].set_index("sim_minutes")["median"]
    parts, oks = [], []
    for c in of_study(inp).labels:
        if c == slow:
            continue
        other = results.cell(tb, c, s)
        other = other[np.isfinite(other["median"].astype(float))].set_index("sim_minutes")["median"]
        common = mine.index.intersection(other.index)
        if len(common) == 0:
            parts.append(f"{c}: no shared checkpoint")
            continue
        higher = int((mine.loc[common].to_numpy(float) > other.loc[common].to_numpy(float)).sum())
        oks.append(higher > MAJORITY * len(common))
        parts.append(f"higher than {c} at {higher}/{len(common)}")
    fin = inp.eval_runs[np.isclose(inp.eval_runs["strength"].astype(float), s)]
    a = fin.loc[fin["condition"] == slow, "ttt_median"].to_numpy(float)
    b = fin.loc[fin["condition"] != slow, "ttt_median"].to_numpy(float)
    shift = stats.hodges_lehmann(a, b)
    final = (f"; final evaluation, {slow} minus the others: {num(shift)} s {interval(*stats.shift_interval(a, b))} "
             "(Hodges-Lehmann, bootstrap 95 %)" if math.isfinite(shift) else "")
    return Claim(f"{slow} without HER has the highest time to target ({pct(s)})", said(paper.DDPG_TTT_HIGHEST),
                 "checkpoints where both have a value: " + "; ".join(parts) + final,
                 f"{slow} median curve higher than each other condition's at > {MAJORITY:.0%} of shared "
                 "checkpoints", verdict(all(oks) if oks else None))


def _ttt_at(q: tuple[float, float, float, int], n: int, minute: float) -> str:
    where = f"at {minute:.1f} min ({q[3]}/{n} runs with a value)"
    return f"{num(q[1])} s {interval(q[0], q[2])} {where}" if q[3] else f"no value {where}"


def _ttt_rise_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    curves = inp.eval_curves.assign(sim_minutes=inp.eval_curves["sim_minutes"].astype(float).round(6))
    t0, t1 = paper.INITIAL_TIME_TO_TARGET_S.number, paper.FINAL_TIME_TO_TARGET_S.number
    for s in of_study(inp).strongest_first:
        part = curves[np.isclose(curves["strength"].astype(float), s)]
        if part.empty:
            out.append(Claim(f"time to target rises from about 0 s to about 0.3 s ({pct(s)})",
                             said(paper.INITIAL_TIME_TO_TARGET_S), "no learning curve",
                             f"first checkpoint within {TTT_TOL_S:.2f} s of {t0:g} s, last within {TTT_TOL_S:.2f} s "
                             f"of {t1:g} s", verdict(None)))
            continue
        first, last = float(part["sim_minutes"].min()), float(part["sim_minutes"].max())
        q_first = stats.quartiles(part.loc[part["sim_minutes"] == first, "ttt_median"].to_numpy(float))
        q_last = stats.quartiles(part.loc[part["sim_minutes"] == last, "ttt_median"].to_numpy(float))
        n_first = int((part["sim_minutes"] == first).sum())
        n_last = int((part["sim_minutes"] == last).sum())
        a, b = _within(q_first[1], t0, TTT_TOL_S), _within(q_last[1], t1, TTT_TOL_S)
        ok = None if a is None or b is None else a and b
        ours = (f"{_ttt_at(q_first, n_first, first)} -> {_ttt_at(q_last, n_last, last)}; median [IQR] over the "
                "runs with a value, all conditions")
        out.append(Claim(f"time to target rises from about 0 s to about 0.3 s ({pct(s)})",
                         said(paper.INITIAL_TIME_TO_TARGET_S), ours,
                         f"|first - {t0:g} s| <= {TTT_TOL_S:.2f} s and |last - {t1:g} s| <= {TTT_TOL_S:.2f} s",
                         verdict(ok)))
    return out


def _success_matrix(curves: pd.DataFrame, condition: str, strength: float, minutes: list[float]) -> np.ndarray:
    part = results.cell(curves, condition, strength)
    if part.empty:
        return np.empty((0, len(minutes)))
    m = part.pivot_table(index="seed", columns="sim_minutes", values="fraction_success", aggfunc="mean")
    return m.reindex(columns=minutes).to_numpy(float)


def _later_plateau_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    study = of_study(inp)
    fs = results.final_summary(inp.eval_runs, inp.eval_curves, study).set_index(["condition", "strength"])
    curves = inp.eval_curves.assign(sim_minutes=inp.eval_curves["sim_minutes"].astype(float).round(6))
    minutes = sorted(float(m) for m in curves["sim_minutes"].unique())
    if len(study.strengths) < 2:  # a claim comparing two forces
        return out
    weak, strong = study.strengths[0], study.strengths[-1]
    w, st = pct(weak), pct(strong)
    for c in study.her:
        r_strong, r_weak = fs.loc[(c, strong)], fs.loc[(c, weak)]
        p_strong, p_weak = float(r_strong["plateau_min"]), float(r_weak["plateau_min"])
        paper_at = {s: paper.plateau(c, s, True) for s in (strong, weak)}
        short = [f"{pct(s)}" for s, r in ((strong, r_strong), (weak, r_weak))
                 if paper_at[s] is not None and not float(r["last_min"]) >= paper_at[s].number - 1e-9]
        ok: bool | None
        if not (math.isfinite(p_strong) and math.isfinite(p_weak)):
            ok, ours = None, f"n/a (plateau undefined: {st} {num(p_strong, 1)}, {w} {num(p_weak, 1)} min)"
        else:
            lo, hi = stats.plateau_shift_interval(minutes, _success_matrix(curves, c, strong, minutes),
                                                  _success_matrix(curves, c, weak, minutes))
            ours = (f"{st}: {num(p_strong, 1)} min, {w}: {num(p_weak, 1)} min ({w} minus {st}: "
                    f"{num(p_weak - p_strong, 1)} min {interval(lo, hi, 1)})")
            ok = None if short else p_weak > p_strong + 1e-9
            if short:
                ours += f"; training at {', '.join(short)} shorter than the paper's plateau"
        out.append(Claim(f"HER plateaus later at {w} than at {st} force ({c})",
                         said(paper.WEAKER_PLATEAUS_LATER) if paper.studied(c) else NOT_IN_PAPER_CELL,
                         ours, f"plateau at {w} > plateau at {st}; n/a if either is undefined or training "
                         "is shorter than the paper's plateau", verdict(ok)))
    return out


def _retrain_claim(inp: ReportInputs) -> Claim:
    lo, hi = paper.RETRAIN_MINUTES_RANGE
    study = of_study(inp)
    fs = results.final_summary(inp.eval_runs, inp.eval_curves, study)
    her = fs[fs["condition"].isin(study.her)]
    usable = her[np.isfinite(her["plateau_min"].astype(float)) & (her["last_min"].astype(float) >= hi - 1e-9)]
    med = float(np.median(usable["plateau_min"].astype(float))) if len(usable) else math.nan
    ok = None if not math.isfinite(med) else lo - PLATEAU_TOL_MIN - 1e-9 <= med <= hi + PLATEAU_TOL_MIN + 1e-9
    cells = ", ".join(f"{r.condition} {pct(r.strength)}: {num(r.plateau_min, 1)}" for r in usable.itertuples())
    ours = (f"median plateau {num(med, 1)} simulated min ({cells})" if len(usable)
            else f"n/a (no HER learning curve of >= {hi:g} min with a plateau)")
    return Claim("a new HER controller trains in 20-25 min (simulated minutes to the plateau)",
                 said(paper.RETRAIN_MINUTES), ours,
                 f"median HER plateau in [{lo - PLATEAU_TOL_MIN:g}, {hi + PLATEAU_TOL_MIN:g}] min", verdict(ok))


def _curve_claims(inp: ReportInputs) -> list[Claim]:
    return (_early_ddpg_claims(inp) + [_ddpg_slowest_claim(inp)] + _ttt_rise_claims(inp)
            + _later_plateau_claims(inp) + [_retrain_claim(inp)])


def _group_pairs(groups: dict[str, np.ndarray]) -> tuple[float, str]:
    """Largest total variation distance between two groups' histograms, and which pair."""
    worst, pair = math.nan, ""
    names = sorted(groups)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            d = float(np.mean([stats.total_variation(x, y) for x, y in zip(groups[a], groups[b])]))
            if math.isfinite(d) and not d <= worst:
                worst, pair = d, f"{a} vs {b}"
    return worst, pair


def _similar_claims(inp: ReportInputs) -> list[Claim]:
    out = []
    hist = results.her_only(inp.coact_hist)
    act: dict[str, np.ndarray] = {}
    for (c, s), g in hist.groupby(["condition", "strength"], sort=True):
        if float(g["count"].sum()) > 0:
            mat = g.pivot_table(index="muscle", columns="bin_lo", values="count", aggfunc="sum", fill_value=0)
            act[f"{c} {pct(s)}"] = mat.to_numpy(float)
    nact: dict[str, np.ndarray] = {}
    for (c, s), g in results.her_only(inp.coact_nactive).groupby(["condition", "strength"], sort=True):
        if float(g["count"].sum()) > 0:
            nact[f"{c} {pct(s)}"] = g.set_index("n_active")["count"].reindex(range(7), fill_value=0).to_numpy(
                float)[None, :]
    for label, groups, pv in (("commanded activation distributions similar across HER groups", act,
                               paper.ACTIVATIONS_SIMILAR),
                              ("coactivation distributions similar across HER groups", nact,
                               paper.COACTIVATION_SIMILAR)):
        worst, pair = _group_pairs(groups) if len(groups) >= 2 else (math.nan, "")
        ours = (f"largest total variation distance {num(worst)} ({pair}; {len(groups)} groups)"
                if math.isfinite(worst) else f"{len(groups)} group(s) with data: nothing to compare")
        out.append(Claim(label, said(pv), ours, f"every pairwise distance <= {SIMILAR_TVD_MAX:.2f}",
                         verdict(_within(worst, 0.0, SIMILAR_TVD_MAX))))
    skews = {k: stats.weighted_skewness(np.arange(7), v[0]) for k, v in nact.items()}
    pooled = results.her_only(inp.coact_nactive).groupby("n_active")["count"].sum()
    g_all = stats.weighted_skewness(pooled.index.to_numpy(float), pooled.to_numpy(float)) if len(pooled) else math.nan
    finite = [v for v in skews.values() if math.isfinite(v)]
    ours = ("skewness " + ", ".join(f"{k}: {num(v)}" for k, v in skews.items()) + f"; pooled {num(g_all)}"
            if skews else "no data")
    out.append(Claim("coactivation distribution left-skewed", said(paper.COACTIVATION_LEFT_SKEWED), ours,
                     "sample skewness of the number of active muscles < 0 in every HER condition x force",
                     verdict(None if not finite else all(v < 0 for v in finite))))
    return out


def _behaviour_claims(inp: ReportInputs) -> list[Claim]:
    runs = inp.behav_runs
    meta = inp.behav_meta or {}
    reaching_min = float(meta.get("reaching_min", BehaviourRule().reaching_min))
    failed = runs[runs["fraction_success"].astype(float) <= 0.0]
    some = runs[(runs["fraction_success"].astype(float) > 0.0) & (runs["label"] != behaviour.REACHING)]
    k_parked, n_failed = int((failed["label"] == behaviour.PARKED).sum()), len(failed)
    k_moving, n_some = int((some["label"] == behaviour.MISSING).sum()), len(some)
    q = stats.quartiles(failed["mean_excitation"].to_numpy(float))
    sat = results.saturation(failed, meta)
    return [
        Claim("failed controllers stay nearly motionless near the limits of motion", said(paper.FAILED_BEHAVIOUR),
              f"parked on a joint stop: {_share(k_parked, n_failed)}" if n_failed else "no failed controller",
              f"> {MAJORITY:.0%} of the controllers with no target acquired are parked",
              verdict(None if not n_failed else k_parked > MAJORITY * n_failed)),
        Claim("failed controllers output stimulation close to 0", said(paper.FAILED_BEHAVIOUR),
              f"mean excitation {num(q[1], 3)} {interval(q[0], q[2], 3)} (median [IQR] of {q[3]})"
              + (f"; saturated commands (below {sat.low:.0%} or above {sat.high:.0%}): median share {num(sat.median)}"
                 if sat is not None else "")
              if q[3] else "no failed controller",
              f"median <= {FAILED_EXCITATION_MAX:.2f}",
              verdict(None if not q[3] else q[1] <= FAILED_EXCITATION_MAX + 1e-12)),
        Claim("borderline controllers move (towards the target)", said(paper.BORDERLINE_BEHAVIOUR),
              f"moving but missing: {_share(k_moving, n_some)}" if n_some
              else "no controller with some but not most targets",
              f"> {MAJORITY:.0%} of the controllers with 0 < success < {reaching_min:.2f} move; 'indirectly' and "
              "'near the edge' are not measured", verdict(None if not n_some else k_moving > MAJORITY * n_some)),
    ]


def still_before(extra: pd.DataFrame, behav_runs: pd.DataFrame) -> pd.Series:
    """Per extra-training row: True if the behaviour stage found the controller still before (parked or motionless).

    False when it moved; NA when the behaviour table lacks the run (or either table lacks its coordinates).
    A nullable boolean Series on ``extra``'s index.
    """
    keys = ["algo", "her", "strength", "seed"]
    out = pd.Series(pd.NA, index=extra.index, dtype="boolean")
    if extra.empty or behav_runs.empty or any(k not in extra.columns or k not in behav_runs.columns for k in keys):
        return out
    # both tables come through inputs.normalize (her bool, strength to 4 dp): their keys match as they are
    label = extra[keys].astype({"seed": int}).merge(
        behav_runs[keys + ["label"]].astype({"seed": int}).drop_duplicates(keys), on=keys, how="left")["label"]
    found = label.notna().to_numpy()
    out[found] = label[found].isin([behaviour.PARKED, behaviour.MOTIONLESS]).to_numpy()
    return out


def _extra_training_claims(inp: ReportInputs) -> list[Claim]:
    """Hook for the extra-training stage (§IV.A): n/a until ``extra_training/runs.csv`` exists."""
    extra = inp.extra_runs
    cls = extra["class"].astype(str).str.strip().str.lower() if len(extra) else pd.Series(dtype=str)
    before = extra["fraction_success_before"].astype(float) if len(extra) else pd.Series(dtype=float)
    after = extra["fraction_success"].astype(float) if len(extra) else pd.Series(dtype=float)
    b = cls == "borderline"
    qb, q0 = stats.quartiles(after[b].to_numpy(float)), stats.quartiles(before[b].to_numpy(float))
    f = cls == "failed"
    still = still_before(extra, inp.behav_runs)
    known = bool(f.any()) and bool(still[f].notna().all())
    moving = pd.Series(False, index=extra.index)
    if known:  # the paper's "controllers that did not produce movement": failed and still before
        moving = f & ~still.fillna(True)
        f = f & still.fillna(False)
    gain = stats.quartiles((after[f] - before[f]).to_numpy(float))
    k_up = int((after[f] > before[f] + 1e-12).sum())
    which = "failed and still (parked or motionless) before" if known else "failed (no target; behaviour unknown)"
    moved = ""
    if known and moving.any():
        gm = stats.quartiles((after[moving] - before[moving]).to_numpy(float))
        moved = f"; failed but moving before: median gain {num(gm[1])} ({gm[3]} controllers)"
    return [
        Claim("extra training: borderline controllers reach nearly 100 %", said(paper.EXTRA_TRAINING_BORDERLINE,
                                                                                "{:.2f}"),
              f"median success {num(q0[1])} -> {num(qb[1])} {interval(qb[0], qb[2])} ({qb[3]} controllers)"
              if qb[3] else "n/a (no extra-training table or no borderline controller)",
              f"median success after >= {SUCCESS_HER_MIN:.2f}",
              verdict(None if not qb[3] else qb[1] >= SUCCESS_HER_MIN - 1e-12)),
        Claim("extra training: failed controllers do not improve", said(paper.EXTRA_TRAINING_FAILED),
              f"{which}: median gain {num(gain[1])} {interval(gain[0], gain[2])}; improved "
              f"{_share(k_up, gain[3])}{moved}"
              if gain[3] else "n/a (no extra-training table or no failed controller without movement)",
              f"median gain <= {FRACTION_TOL:.2f} (controllers that did not move)",
              verdict(None if not gain[3] else gain[1] <= FRACTION_TOL + 1e-12)),
    ]


_COMPARISON_LABEL = {"trained": "fraction of controllers trained", "final success": "final success",
                     "plateau": "plateau time"}
_COMPARISON_PAPER = {"trained": ("HER higher", "Table I, §III.A"), "final success": ("HER higher", "§III.B-C, Figs 3A/4A"),
                     "plateau": ("HER earlier", "§III.B-C")}


def _comparison_claims(inp: ReportInputs) -> list[Claim]:
    """HER against no HER per algorithm x strength, as the paper's comparisons (armrepro.report.comparisons)."""
    out = []
    for c in comparisons.compare(inp.eval_runs, inp.eval_curves):
        ok = None if c.verdict == comparisons.NA else c.verdict == comparisons.HOLDS
        out.append(Claim(f"HER vs no HER: {_COMPARISON_LABEL[c.metric]} ({c.where})",
                         f"paper: {_COMPARISON_PAPER[c.metric][0]}, {c.paper_her} vs {c.paper_no_her} "
                         f"({_COMPARISON_PAPER[c.metric][1]})",
                         f"{c.her} vs {c.no_her}; HER − no HER {c.effect_text()}; {c.verdict}",
                         f"{comparisons.TESTS[c.metric]}; agrees when Holm p < {comparisons.ALPHA:g} with the "
                         "paper's sign", verdict(ok)))
    return out


def evaluate_claims(inp: ReportInputs) -> list[Claim]:
    """Every textual claim of the paper with our value, the agreement rule and the verdict."""
    return (_trained_claims(inp) + _comparison_claims(inp) + _final_claims(inp) + _curve_claims(inp) + _coactivation_claims(inp)
            + _similar_claims(inp) + _shrink_claims(inp) + _behaviour_claims(inp) + _extra_training_claims(inp)
            + _cost_claims(inp))


def summary_counts(claims: list[Claim]) -> pd.Series:
    """Number of claims per verdict (agrees, differs, n/a)."""
    return pd.Series([c.verdict for c in claims]).value_counts().reindex([AGREES, DIFFERS, NA], fill_value=0)
