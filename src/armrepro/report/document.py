"""Assemble ``report.md`` and its figures from the stage tables (see :func:`write_report`)."""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from armrepro.analysis import behaviour
from armrepro.arm import ArmParams
from armrepro.logs import FORMAT_METADATA
from armrepro.logs.complete import IncompleteLogError, read_complete_log
from armrepro.publish import tables
from armrepro.report import backends
from armrepro.report import claims as claims_mod
from armrepro.report import examples, figures, findings, model_figure, paper, results, stats, why
from armrepro.report import tables as T
from armrepro.report.conditions import of_study, present
from armrepro.report.study_arm import StudyArm, study_arm
from armrepro.report.inputs import (ReportInputs, bad_inputs, missing_runs, partial_reasons, resolve_log,
                                    stale_runs, under)
from armrepro.runs.layout import RunKey

FIGURE_FILES: dict[str, str] = {
    "fig1": "fig1_arm_model.png",
    "fig3": "fig3_learning_curves_100.png",
    "fig4": "fig4_learning_curves_50.png",
    "fig5": "fig5_example_reaches.png",
    "fig6": "fig6_smaller_targets_100.png",
    "fig7": "fig7_smaller_targets_50.png",
    "supp1": "suppfig1_activations_100.png",
    "supp2": "suppfig2_activations_50.png",
    "supp3": "suppfig3_coactivation.png",
}
BACKENDS_FIGURE = "backends_learning_curves.png"  # only drawn when the backend comparison has data
MAX_LISTED_MISSING = 40
MIN_REFERENCE_SEEDS = 16  # issue 6: >= 16 seeds per backend for the statistical comparison


def _figure_file(kind: str, number: int | None, what: str, strength: float) -> str:
    """The PNG of a per-strength figure: the paper's figure's (FIGURE_FILES), else named after what and the force."""
    key = f"{kind}{number}"
    return FIGURE_FILES[key] if number is not None and key in FIGURE_FILES else f"{what}_{100 * strength:g}.png"


def _heading(number: int | None, what: str, strength: float, supplementary: bool = False) -> str:
    """'## Fig 3 — learning curves, 100 % muscle force', or without a figure of the paper, says so."""
    where = f"{what}, {100 * strength:g} % muscle force"
    if number is None:
        return f"## {where[0].upper()}{where[1:]} (no figure of the paper)"
    return f"## {'Supplementary ' if supplementary else ''}Fig {number} — {where}"


def _either(labels: tuple[str, ...]) -> str:
    """'DDPG-HER or TD3-HER' (the HER conditions of a study; 'HER' when it has none)."""
    if not labels:
        return "HER"
    return labels[0] if len(labels) == 1 else ", ".join(labels[:-1]) + " or " + labels[-1]


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path, start)).as_posix()


def _image(title: str, path: Path, report_dir: Path) -> str:
    return f"![{title}]({_rel(path, report_dir)})"


def _stale_warning(inp: ReportInputs) -> list[str]:
    stale = stale_runs(inp)
    if not stale:
        return []
    lines = [f"> **⚠ WARNING: {len(stale)} STALE RUN(S).** These runs were trained by other code (or with "
             "other code defaults) than the code that made this report, and were kept on request "
             "(`keep_stale` / `pipeline.keep-stale`); their numbers may not be what the current code gives.", ">"]
    lines += [f"> - `{r}`" for r in stale[:MAX_LISTED_MISSING]]
    if len(stale) > MAX_LISTED_MISSING:
        lines.append(f"> - ... and {len(stale) - MAX_LISTED_MISSING} more")
    return lines + [""]


def _bad_inputs_warning(inp: ReportInputs) -> list[str]:
    bad = bad_inputs(inp)
    if not bad:
        return []
    runs = sorted({(b["stage"], b["run"]) for b in bad})
    lines = [f"> **⚠ WARNING: {len(bad)} UNREADABLE INPUT(S) SKIPPED.** These inputs were truncated, "
             "damaged or broke their schema; the stages left them out on request (`--allow-bad-inputs` / "
             f"`pipeline.allow-bad-inputs`), so {len(runs)} run(s) are missing from the stage(s) named "
             "below. Retrain or re-evaluate them for a complete report.", ">"]
    lines += [f"> - {b['stage']}: `{b['run']}`: `{b['file']}`: {b['reason']}"
              for b in bad[:MAX_LISTED_MISSING]]
    if len(bad) > MAX_LISTED_MISSING:
        lines.append(f"> - ... and {len(bad) - MAX_LISTED_MISSING} more")
    return lines + [""]


def _warning(inp: ReportInputs) -> list[str]:
    reasons = partial_reasons(inp)
    if not reasons:
        return _bad_inputs_warning(inp) + _stale_warning(inp)
    miss = missing_runs(inp)
    lines = _bad_inputs_warning(inp) + _stale_warning(inp)
    lines += ["> **⚠ WARNING: PARTIAL RUN SET.** This report does not cover every run the profile asks for; "
              "fractions, medians and tests below are computed on the runs present only.", ">"]
    lines += [f"> - {r}" for r in reasons]
    if miss:
        lines += [">", f"> Missing runs ({len(miss)}):", ">"]
        lines += [f"> - `{m}`" for m in miss[:MAX_LISTED_MISSING]]
        if len(miss) > MAX_LISTED_MISSING:
            lines.append(f"> - ... and {len(miss) - MAX_LISTED_MISSING} more")
    return lines + [""]


def _fmt_hours(seconds: float) -> str:
    return T.NA if not math.isfinite(seconds) else f"{seconds / 3600:.2f} h ({seconds:.0f} s)"


def _header(inp: ReportInputs, report_dir: Path) -> list[str]:
    m = inp.eval_meta
    runs = inp.eval_runs
    versions = m.get("versions") if isinstance(m.get("versions"), dict) else {}
    commit = m.get("git_commit") or versions.get("git_commit") or "unknown"
    counts = runs.groupby(["condition", "strength"]).size()
    conds = of_study(inp)
    per_cell = [int(counts.get((c, s), 0)) for c in conds.labels for s in conds.strengths] or [0]
    wall = float(runs["train_wall_s"].astype(float).sum()) if len(runs) else math.nan
    cpu = float(runs["train_cpu_s"].astype(float).sum()) if len(runs) else math.nan
    stage_walls = {s: inp.meta.get(s, {}).get("stage_wall_s") for s in ("evaluate", "shrink_target",
                                                                         "coactivation")}
    stage_walls |= {s: (m_ or {}).get("stage_wall_s") for s, m_ in (("behaviour", inp.behav_meta),
                                                                    ("robustness", inp.robust_meta))}
    n_paper = int(paper.SEEDS_PER_CONDITION.number)
    n_cells = len(paper.TABLE_I)  # the paper's condition x force cells
    expected = f"{m.get('expected_runs', T.NA)} / {m.get('finished_runs', T.NA)}"
    steps = results.stats.median_range(runs["train_steps"].to_numpy(float))
    rows = [
        ["profile", str(m.get("profile", "unknown")), "paper (the published protocol)"],
        ["seeds per condition (profile)", str(m.get("n_seeds", T.NA)),
         paper.SEEDS_PER_CONDITION.label("{:d}")],
        ["runs found per condition x force", f"{min(per_cell)}-{max(per_cell)} (total {len(runs)})",
         f"paper: {n_paper} x {n_cells} = {n_paper * n_cells} ({paper.SEEDS_PER_CONDITION.source})"],
        ["expected / finished runs (evaluate meta)", expected, ""],
        ["training steps per run", T.num(steps[0], 0) if steps[3] else T.NA,
         paper.TOTAL_TIMESTEPS.label("{:d}")],
        ["evaluation reaches per controller", str(m.get("n_reaches", T.NA)),
         paper.EVAL_REACHES.label("{:d}")],
        ["code fingerprint of the runs (evaluate meta)", f"`{m.get('code_fingerprint') or 'unknown'}`", ""],
        (["git commit of the code (clean; matched by the runs' code fingerprint)",
          f"`{inp.provenance['commit']}` ({inp.provenance['how']}; the runs recorded `{inp.provenance['recorded_commit']}`)",
          ""] if inp.provenance else
         ["git commit (the first run's training; runs of one fingerprint may span commits)", f"`{commit}`", ""]),
        ["total training compute (sum over runs)", f"wall {_fmt_hours(wall)}; CPU {_fmt_hours(cpu)}", ""],
        ["stage wall time", "; ".join(f"{k} {T.num(v, 1)} s" for k, v in stage_walls.items()
                                      if v is not None) or T.NA, ""],
    ]
    out = ["## Run set", "", T.markdown(["item", "ours", "paper"], rows), ""]
    if m.get("profile") not in (None, "paper"):
        out += [f"_Profile `{m.get('profile')}` is not the paper's protocol (fewer seeds and/or shorter "
                "training): comparisons with the paper's numbers are indicative only._", ""]
    if inp.missing_meta:
        out += ["_Metadata files not found (fields shown as n/a): "
                + ", ".join(f"`{_rel(Path(p), report_dir)}`" for p in inp.missing_meta) + "._", ""]
    if versions:
        shown = {k: v for k, v in versions.items() if not (inp.provenance and k == "git_commit")}  # in the row above
        out += ["Library versions (evaluate stage):", "",
                T.markdown(["library", "version"], [[k, str(shown[k])] for k in sorted(shown)]), ""]
    return out


def _arm_source(drawn: StudyArm, report_dir: Path) -> str:
    """Where the drawn arm comes from, for the Fig 1 caption."""
    if drawn.source is not None:
        return (f"the study's own arm: the `arm` section of `{_rel(drawn.source, report_dir)}`, one of its runs, as "
                "`armrepro.arm.ArmParams`")
    return f"`armrepro.arm.ArmParams()`, the default arm, not read from the study: {drawn.why_default}"


def _weaker(strengths: tuple[float, ...]) -> str:
    """'the study's 50 % condition halves them' for the strengths below 1 (empty without one)."""
    parts = [f"the study's {T.pct(s)} condition {'halves them' if s == 0.5 else f'scales them by {s:g}'}"
             for s in strengths if s < 1.0]
    return f" ({'; '.join(parts)})" if parts else ""


def _fig1(inp: ReportInputs, drawn: StudyArm, figs: Path, report_dir: Path, dpi: int = figures.DPI) -> list[str]:
    """The model section: Fig 1 drawn from the study's arm (``drawn``) and its muscle table."""
    arm = drawn.params
    path = model_figure.arm_model(arm, figs / FIGURE_FILES["fig1"], dpi=dpi)
    q1, q2 = (math.degrees(v) for v in model_figure.posture(arm))
    return ["## The arm model (Fig 1)", "", _image("Fig 1", path, report_dir), "",
            f"Fig 1 as drawn by this project from its own parameters ({_arm_source(drawn, report_dir)}; "
            "`docs/model.md` explains every value), **not the paper's image**. "
            "The paper's Fig 1 (its caption) shows the same layout: shoulder at the origin, +x to the right, "
            "+y anterior, "
            "upper arm blue, forearm orange, muscles A-F in the order below. Posture drawn: q = "
            f"({q1:.0f}°, {q2:.0f}°), the muscles' optimal-length posture `q_opt`. Each muscle is a line offset "
            "from the bones by its constant moment arm at each joint it crosses (+ = the counter-clockwise side = "
            "flexor; solid = flexor, dashed = extensor); where the lines begin and end is for drawing only. "
            f"Forces at strength 1.0{_weaker(of_study(inp).strengths)}. Joint stops: "
            f"`{arm.joint_stops}` (`arm.joint_stops`; docs/model.md, \"Joint limits\").", "",
            T.markdown(model_figure.MUSCLE_HEADERS[1:], [r[1:] for r in model_figure.muscle_rows(arm)]), ""]


def _table_i(inp: ReportInputs) -> list[str]:
    conds = of_study(inp)
    t1 = results.table_i(inp.eval_runs, conds)
    return [
        "## Table I — fraction of controllers successfully trained", "",
        "A controller is *successfully trained* when it acquired at least one 7.5 cm target in the final "
        "evaluation (column `trained` of the evaluate stage). Ours: k/n with a 95 % Wilson score interval. "
        "Paper: the published fraction; k/32 is derived from it (32 controllers per condition, §III.A; the "
        "derived counts reproduce the paper's 60/64, 62/64, 95 % and 52 %). *Fisher p, ours vs paper* tests "
        "whether our count is compatible with the paper's (two-sided Fisher exact test).", "",
        T.table_i_grid(t1), "", T.table_i(t1), "",
        *_table_i_sensitivity(inp),
        "HER vs no HER (two-sided Fisher exact test on trained / not trained), per algorithm and force:", "",
        T.her_tests(results.her_tests(inp.eval_runs, conds)), "",
    ]


def _table_i_sensitivity(inp: ReportInputs) -> list[str]:
    if inp.eval_reaches.empty:
        return []
    sens = results.table_i_start_sensitivity(inp.eval_runs, inp.eval_reaches, of_study(inp))
    return ["Sensitivity: successes at t = 0. The arm starts each reach where the previous one ended, and "
            "about 10 % of the targets lie within 7.5 cm of the start, so a reach can succeed with time to "
            "target 0 s by the arm merely staying put for the dwell time. Table I counted again without "
            "those reaches (evaluate stage's per-reach table):", "", T.table_i_start_sensitivity(sens), ""]


def _robustness(inp: ReportInputs) -> list[str]:
    out = ['## How robust is "trained"? (Table I over independent target sequences)', ""]
    meta, cells = inp.robust_meta, inp.robust_cells
    if meta is not None and meta.get("off"):
        return out + ["_The robustness stage is off in this study (`robustness.n-sequences: 0` in params.yaml, the "
                      "quick profile's default, which keeps the first report within minutes); the paper study "
                      "evaluates 10 sequences: `dvc exp run -S robustness.n-sequences=10`._", ""]
    if meta is None or cells.empty:
        return out + ["_The robustness stage was not run (python -m armrepro.stages.robustness, or dvc repro)._",
                      ""]
    n_seq, n_reach = meta.get("n_sequences", "?"), meta.get("n_reaches", "?")
    out += ["Table I rests on one evaluation per controller: one sequence of targets (the run's evaluation "
            "seed), in which a single success makes a controller *trained*. The robustness stage evaluates "
            f"every final controller again on {n_seq} independent target sequences of {n_reach} reaches "
            "(`armrepro.stages.robustness`: the same env and radius, exploration off, seeds derived with "
            "numpy `SeedSequence` from the run seed, a stage tag and the sequence index). Per cell: the "
            "paper's count; ours in the main evaluation (evaluate stage); the expected trained fraction = "
            "mean over the sequences of (runs trained on the sequence) / (runs), with its 2.5-97.5 % "
            "percentiles and min-max over the sequences; the same with successes at t = 0 left out "
            "(a target that spawned on the hand, held for the dwell: time to target 0); the runs trained "
            "on every and on no sequence; and the main evaluation's trained runs whose only successes "
            "were at t = 0.", ""]
    rows = []
    conds = present(cells)  # the cells the robustness stage evaluated (its own table names them)
    for s in conds.strengths:
        for c in conds.labels:
            part = results.cell(cells, c, s)
            if part.empty:
                continue
            r = part.iloc[0]
            n = int(r["n_runs"])
            k_only, share = r["single_trained_only_at_start"], r["single_share_only_at_start"]
            only = (f"{int(k_only)}/{int(r['single_trained'])} = {T.num(share)}"
                    if not pd.isna(k_only) and int(r["single_trained"]) else
                    ("0 trained" if not pd.isna(k_only) else T.NA))
            pn, pk = int(paper.SEEDS_PER_CONDITION.number), paper.table_i_count(c, s)
            rows.append([T.pct(s), c, T.NOT_IN_PAPER if pk is None else f"{paper.TABLE_I[(c, s)]:.2f} ({pk}/{pn})",
                         f"{int(r['single_trained'])}/{n}",
                         _spread_cell(r, "trained_fraction"), _spread_cell(r, "trained_fraction_excl_inside"),
                         f"{int(r['n_runs_always_trained'])} / {int(r['n_runs_never_trained'])} of {n}",
                         only])
    out += [T.markdown(["force", "condition", f"paper ({paper.TABLE_I_SOURCE})", "ours: main evaluation",
                        f"ours: expected over {n_seq} sequences [2.5-97.5 %] (min-max)",
                        "without successes at t = 0", "runs trained on every / no sequence",
                        "main-evaluation trained runs only by successes at t = 0"], rows), ""]
    if meta.get("partial") or meta.get("n_bad_inputs"):
        out += [f"_The robustness stage ran on {meta.get('evaluated_runs', '?')} runs "
                f"({len(meta.get('missing_runs') or [])} missing, {meta.get('n_bad_inputs', 0)} skipped for "
                "unreadable inputs)._", ""]
    return out


def _spread_cell(r: pd.Series, prefix: str) -> str:
    """'mean [p2.5, p97.5] (min-max)' of a robustness cell's per-sequence trained fractions."""
    return (f"{T.num(r[f'{prefix}_mean'])} {T.interval(r[f'{prefix}_p025'], r[f'{prefix}_p975'])} "
            f"({T.num(r[f'{prefix}_min'])}-{T.num(r[f'{prefix}_max'])})")


def _learning(inp: ReportInputs, figs: Path, report_dir: Path, dpi: int = figures.DPI) -> list[str]:
    sb, tb = results.curve_bands(inp.eval_curves)
    conds = of_study(inp)
    fs = results.final_summary(inp.eval_runs, inp.eval_curves, conds)
    tests = results.her_curve_tests(inp.eval_runs, conds)
    captions = {3: paper.FIG3_CAPTION, 4: paper.FIG4_CAPTION}
    out: list[str] = []
    for s in conds.strongest_first:
        number = paper.LEARNING_CURVE_FIGURES.get(s)
        path = figures.learning_curves(sb, tb, s, figs / _figure_file("fig", number, "learning_curves", s), number,
                                       conds, dpi=dpi)
        cap = captions.get(number) if number is not None else None
        out += [
            _heading(number, "learning curves", s), "",
            _image(f"Fig {number}" if number else f"learning curves, {T.pct(s)}", path, report_dir), "",
            "Panel A: fraction of the evaluation reaches that succeeded, per run and checkpoint; line = "
            "median across the runs of a condition, band = 25th-75th percentile (linear interpolation). "
            "Panel B: a run's time to target at a checkpoint is the median over its successful reaches and "
            "is undefined (NaN) when it had none; the line and band are the median and IQR over the runs "
            "**that have a value** at that checkpoint, and are absent where no run has one (as in the "
            f"paper, whose {paper.NO_TARGETS_EARLY_CONDITION} curve starts late). Dashed/dotted grey and coloured "
            "lines are the paper's values stated in its text (the paper's figures are not digitised).", "",
            *([f"{cap.label()}.", ""] if cap is not None else []),
            "Final evaluation and plateau (first simulated minute at which the median success curve reaches "
            "95 % of its final value):", "",
            T.final_summary(fs, s, conds.her), "",
            T.her_curve_tests(tests, s), "",
        ]
    return out


def _picked_examples(inp: ReportInputs) -> dict[str, pd.Series | None]:
    """The Fig 5 example run of each role (None: no logged run for it), by the rule of :mod:`examples`."""
    runs = inp.eval_runs
    logs = [resolve_log(m, inp.outputs) for m in runs["mcap"]]
    return examples.pick_examples(runs[np.asarray([p is not None for p in logs], dtype=bool)])  # a row mask, if empty


def _read_example_log(inp: ReportInputs, r: pd.Series) -> Any:
    """The complete log of example run ``r``, or None after recording it in ``inp.bad_inputs_found``."""
    path = resolve_log(r["mcap"], inp.outputs)
    try:
        return read_complete_log(path)  # type: ignore[arg-type]
    except IncompleteLogError as exc:  # counted: the report stage stops unless bad inputs are allowed
        run = RunKey(str(r["algo"]), bool(r["her"]), float(r["strength"]), int(r["seed"])).relpath
        entry = {"stage": "report", "run": run, "file": Path(path).as_posix(),  # type: ignore[arg-type]
                 "reason": str(exc).removeprefix(f"{path}: ")}
        if entry not in inp.bad_inputs_found:
            inp.bad_inputs_found.append(entry)
        return None


def check_example_logs(inp: ReportInputs) -> list[dict[str, str]]:
    """Read the logs Fig 5 will show; the unreadable ones (also kept in ``inp.bad_inputs_found``)."""
    for r in _picked_examples(inp).values():
        if r is not None:
            _read_example_log(inp, r)
    return list(inp.bad_inputs_found)


def _fig5_panels(inp: ReportInputs,
                 arm: ArmParams) -> tuple[list[figures.ReachPanel], list[list[str]], list[str]]:
    """Fig 5 panels, their table rows and any log warnings, by the rule of :mod:`examples`."""
    picked = _picked_examples(inp)
    panels, rows, notes = [], [], []
    for role in examples.ROLES:
        r = picked[role]
        pv = paper.FIG5_EXAMPLES[role]
        if r is None:
            panels.append(figures.ReachPanel(role, f"{role}: n/a", message="no run for this role (n/a)"))
            rows.append([role, T.NA, T.NA, T.NA, T.NA, f"{pv.text()} ({pv.source})"])
            continue
        who = f"{r['condition']}, {T.pct(r['strength'])}, seed {int(r['seed'])}"
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            log = _read_example_log(inp, r)
        notes += [f"{role}: {w.message}" for w in caught]
        if log is None:
            panels.append(figures.ReachPanel(role, f"{role}: {who}", message="log unreadable (see the top)"))
            rows.append([role, who, T.num(r["fraction_success"]), T.NA, T.NA, f"{pv.text()} ({pv.source})"])
            continue
        reach = examples.choose_reach(log.reaches, arm, examples.PREFER_SUCCESS[role])
        steps = log.steps[log.steps["reach"] == reach] if reach is not None else log.steps.iloc[:0]
        if steps.empty:
            panels.append(figures.ReachPanel(role, f"{role}: {who}", message="no steps in the log (n/a)"))
            rows.append([role, who, T.num(r["fraction_success"]), T.NA, T.NA, f"{pv.text()} ({pv.source})"])
            continue
        fmt_meta = log.metadata.get(FORMAT_METADATA, {})
        try:
            l1 = float(fmt_meta.get("upper_arm_length", "nan"))
        except ValueError:
            l1 = math.nan
        elbow, hand = examples.arm_points(steps, arm, l1 if math.isfinite(l1) else None)
        summ = log.reaches[log.reaches["reach"] == reach].iloc[0]
        outcome = (f"success, time to target {float(summ['time_to_target']):.2f} s" if bool(summ["success"])
                   else "failed")
        last = steps.iloc[-1]
        panels.append(figures.ReachPanel(
            role,
            f"{role}: {who}\nfinal success {float(r['fraction_success']):.2f}; reach {reach}: {outcome}",
            elbow=elbow, hand=hand, target=(float(last["target_x"]), float(last["target_y"])),
            radius=float(last["radius"])))
        rows.append([role, who, T.num(r["fraction_success"]), str(reach), outcome,
                     f"{pv.text()} ({pv.source})"])
    return panels, rows, notes


def _fig5(inp: ReportInputs, arm: ArmParams, figs: Path, report_dir: Path, dpi: int = figures.DPI) -> list[str]:
    panels, rows, notes = _fig5_panels(inp, arm)
    path = figures.example_reaches(panels, figs / FIGURE_FILES["fig5"], arm, dpi=dpi)
    rule = examples.__doc__.split("The rule (also printed in the report):", 1)[1].strip()
    out = ["## Fig 5 — example reaches", "", _image("Fig 5", path, report_dir), "",
           "How the examples are chosen (from the evaluate stage's table and MCAP logs):", "", rule, "",
           T.markdown(["role", "ours: run", "ours: final success", "ours: reach", "ours: outcome",
                       "paper's example"], rows), ""]
    if notes:
        out += ["Log warnings: " + "; ".join(notes), ""]
    return out


def _shrink(inp: ReportInputs, figs: Path, report_dir: Path, dpi: int = figures.DPI) -> list[str]:
    sb, tb = results.shrink_bands(inp.shrink_runs)
    summ = results.shrink_summary(inp.shrink_runs)
    conds = of_study(inp)
    out: list[str] = []
    for s in conds.strongest_first:
        number = paper.SMALLER_TARGET_FIGURES.get(s)
        path = figures.shrink_curves(sb, tb, s, figs / _figure_file("fig", number, "smaller_targets", s), number,
                                     conds, dpi=dpi)
        out += [_heading(number, "smaller targets", s), "",
                _image(f"Fig {number}" if number else f"smaller targets, {T.pct(s)}", path, report_dir), "",
                "Controllers trained on 7.5 cm targets, evaluated on smaller targets without retraining. "
                "Line = median across runs, band = 25th-75th percentile; time to target over the runs with "
                "a value (a run with no successful reach at a radius has none).", "",
                f"{paper.SHRINK_CAPTION.label()}.", "",
                T.shrink_summary(summ, s, conds.labels), ""]
    return out


def _supplementary(inp: ReportInputs, figs: Path, report_dir: Path, dpi: int = figures.DPI) -> list[str]:
    meta = inp.meta.get("coactivation", {})
    hist_her = results.her_only(inp.coact_hist)
    conds = of_study(inp)
    nobody = f"No {_either(conds.her)} controller passed the > 90 % final-success rule"
    out: list[str] = []
    for s in conds.strongest_first:
        number = paper.ACTIVATION_FIGURES.get(s)
        path = figures.activation_histograms(inp.coact_hist, inp.coact_extremes, s,
                                             figs / _figure_file("supp", number, "activations", s), number, conds.her,
                                             dpi=dpi)
        have = float(hist_her[np.isclose(hist_her["strength"], s)]["count"].sum()) > 0
        out += [_heading(number, "activation distributions", s, supplementary=True), "",
                _image(f"Supplementary Fig {number}" if number else f"activations, {T.pct(s)}", path, report_dir), ""]
        if not have:
            out += [f"_{nobody} at {100 * s:g} % force: there is no activation distribution to show (n/a)._", ""]
        ext = inp.coact_extremes[(inp.coact_extremes["muscle"] == "all")
                                 & np.isclose(inp.coact_extremes["strength"], s)]
        rows = [[c, str(int(r["n_commands"])), T.num(r["frac_below"]), T.num(r["frac_above"]),
                 T.num(r["frac_extreme"]), paper.EXTREME_FRACTION.text("{:.2f}")]
                for c in conds.her for _, r in ext[ext["condition"] == c].iterrows()]
        if rows:
            out += [T.markdown(["condition", "commands", "ours: < 5 %", "ours: > 95 %", "ours: either",
                                f"paper: either ({paper.EXTREME_FRACTION.source})"], rows), ""]
    path = figures.coactivation_counts(inp.coact_nactive, figs / FIGURE_FILES["supp3"], conds.her,
                                       conds.strongest_first, dpi=dpi)
    out += ["## Supplementary Fig 3 — number of coactivated muscles", "",
            _image("Supplementary Fig 3", path, report_dir), ""]
    na = results.her_only(inp.coact_nactive)
    rows = []
    for (s, c), g in sorted(na.groupby(["strength", "condition"]), key=lambda kv: (-kv[0][0], kv[0][1])):
        total = float(g["count"].sum())
        if total <= 0:
            continue
        f = g.set_index("n_active")["count"].reindex(range(7), fill_value=0).astype(float) / total
        rows.append([c, T.pct(s), str(int(total)), str(int(f.idxmax())), T.num(f.loc[3]),
                     T.num(f.loc[4:].sum())])
    if rows:
        pooled = results.nactive_pooled(inp.coact_nactive)
        every = "both" if len(conds.strengths) == 2 else "all"
        rows.append(["pooled", every, str(int(na["count"].sum())), str(int(pooled.idxmax())),
                     T.num(pooled.loc[3]), T.num(pooled.loc[4:].sum())])
        rows.append([f"paper ({paper.COACTIVATION_EXACTLY_3.source})", "both", T.NA,
                     str(paper.COACTIVATION_MODE.value), paper.COACTIVATION_EXACTLY_3.text("{:.2f}"),
                     paper.COACTIVATION_MORE_THAN_3.text("{:.2f}")])
        out += [T.markdown(["condition", "force", "time steps", "mode", "exactly 3", "more than 3"], rows),
                ""]
    else:
        out += [f"_{nobody}: no coactivation counts to show (n/a)._", ""]
    sel = (f"Included controllers: {meta.get('n_runs', T.NA)} (final success > "
           f"{meta.get('min_success', T.NA)}); "
           f"a muscle counts as active above {meta.get('active_threshold', 0.1)}; signal: "
           f"{meta.get('signal', 'commanded excitation')}. Paper: final success > "
           f"{paper.COACT_MIN_SUCCESS.text('{:.2f}')}, active above {paper.ACTIVE_THRESHOLD.text('{:.2f}')} "
           f"({paper.ACTIVE_THRESHOLD.source}).")
    return out + [sel, ""]


def _behaviour(inp: ReportInputs) -> list[str]:
    out = ["## What the final controllers do (§IV.A, Fig 5)", ""]
    meta, runs = inp.behav_meta, inp.behav_runs
    if meta is None or runs.empty:
        return out + ["_The behaviour stage was not run (python -m armrepro.stages.behaviour, or dvc repro)._", ""]
    labels = list(behaviour.LABELS)
    rows = []
    for (cond, s), part in runs.groupby(["condition", "strength"], sort=False):
        rows.append([cond, T.pct(float(s)), len(part), *[int((part["label"] == lab).sum()) for lab in labels]])
    order = of_study(inp).order
    rows.sort(key=lambda r: (order.get(str(r[0]), len(order)), r[1]))
    out += ["Each controller's final evaluation, labelled by `armrepro.analysis.behaviour`: **reaching** = at least "
            f"{meta['reaching_min']:.0%} of targets acquired; otherwise a hand whose median path per reach is "
            f"below {meta['still_path_m'] * 100:g} cm is still, **parked on a joint stop** when a joint is on its "
            f"limit for at least {meta['stop_share']:.0%} of the steps and **motionless in the workspace** when "
            "not; the rest is **moving but missing**.", "",
            T.markdown(["condition", "force", "runs", *labels], rows), ""]
    failed = runs[runs["fraction_success"] <= 0.0]
    some = runs[(runs["fraction_success"] > 0.0) & (runs["label"] != behaviour.REACHING)]
    still = failed["label"].isin([behaviour.PARKED, behaviour.MOTIONLESS])
    parked = failed["label"] == behaviour.PARKED
    cmp = [["controllers that acquired no target", f"{len(failed)}",
            f"{T.num(still.mean()) if len(failed) else T.NA} still "
            f"({T.num(parked.mean()) if len(failed) else T.NA} on a joint stop); median mean excitation "
            f"{T.num(failed['mean_excitation'].median()) if len(failed) else T.NA}; median share of saturated "
            f"commands {_saturated(results.saturation(failed, meta))}",
            f"paper ({paper.FAILED_BEHAVIOUR.source}): {paper.FAILED_BEHAVIOUR.text()}"],
           ["controllers that acquired some targets (not reaching)", f"{len(some)}",
            f"{T.num((some['label'] == behaviour.MISSING).mean()) if len(some) else T.NA} moving but missing; "
            f"median hand path per reach {T.num(some['path_per_reach'].median(), 3) if len(some) else T.NA} m",
            f"paper ({paper.BORDERLINE_BEHAVIOUR.source}): {paper.BORDERLINE_BEHAVIOUR.text()}"]]
    out += [T.markdown(["controllers", "n", "ours", "paper"], cmp), ""]
    if len(failed):
        q = failed[["final_q1_deg", "final_q2_deg"]].round(0).value_counts().head(3)
        where = "; ".join(f"({a:.0f}°, {b:.0f}°): {n}" for (a, b), n in q.items())
        out += [f"Most common final postures of the controllers that acquired no target (shoulder, elbow): {where}.", ""]
    return out


def _saturated(sat: results.Saturation | None) -> str:
    """A median share of saturated commands with its cut, or n/a (behaviour tables before the column)."""
    return T.NA if sat is None else f"{T.num(sat.median)} (below {sat.low:.0%} or above {sat.high:.0%})"


def _extra(inp: ReportInputs) -> list[str]:
    out = ["## Extra training (§IV.A)", ""]
    ex = inp.extra_runs
    if ex.empty:
        return out + ["_The extra-training stage did not run (params.yaml `extra_training.max-per-class: 0`, the "
                      "quick default; `dvc exp run -S extra_training.max-per-class=3` runs it)._", ""]
    rows = []
    ex = ex.assign(still=claims_mod.still_before(ex, inp.behav_runs))
    for (cond, s, cls), part in ex.groupby(["condition", "strength", "class"], sort=True):
        before, after = (part[c].astype(float) for c in ("fraction_success_before", "fraction_success"))
        still = part["still"]
        n_still = f"{int(still.sum())}" if still.notna().all() else "n/a"
        rows.append([cond, T.pct(float(s)), cls, len(part), n_still, T.num(before.median()), T.num(after.median()),
                     int((after >= 0.9).sum()), int((after > before).sum())])
    out += ["Failed (no target) and borderline (some targets, below 90 %) controllers of the main study, trained "
            "on for another budget from their own end state (`final_state/`: weights, optimizers, replay "
            "buffer), and evaluated on their own evaluation targets. Paper: borderline controllers \"were able "
            "to learn to acquire nearly 100% of targets\"; for those \"that did not produce movement\" extra "
            "training \"did not improve results\".", "",
            T.markdown(["condition", "force", "class", "controllers", "still before (parked or motionless)",
                        "median success before", "after", "after >= 0.90", "improved"], rows), "",
            "_still before_: the behaviour stage's label of the controller before extra training (n/a without "
            "that stage); the claim \"failed controllers do not improve\" is tested on the failed controllers "
            "that were still, the paper's \"controllers that did not produce movement\"._", ""]
    return out


def reading_findings(index: dict[str, Any] | None) -> dict[str, list[findings.Finding]]:
    """The headline findings of every study of a readings index, by study name (empty without an index)."""
    if not index or not index.get("studies"):
        return {}
    return {str(st["name"]): findings.compute(why.load_study(why.study_dir(st, index))) for st in index["studies"]}


def _findings(inp: ReportInputs) -> list[str]:
    return findings.section(findings.compute(inp), reading_findings(inp.sensitivity_index) or None)


def _claims(inp: ReportInputs) -> list[str]:
    cl = claims_mod.evaluate_claims(inp)
    counts = claims_mod.summary_counts(cl)
    rules = claims_mod.__doc__.split("Tolerances (absolute unless stated):", 1)[1].strip()
    return ["## The paper's claims", "",
            f"{counts[claims_mod.AGREES]} agree, {counts[claims_mod.DIFFERS]} differ, "
            f"{counts[claims_mod.NA]} n/a (not enough data).", "",
            T.claims(cl), "", "Agreement rules (tolerances absolute unless stated):", "", rules, ""]


def _cost(inp: ReportInputs) -> list[str]:
    return ["## Training cost per run", "",
            "Measured by the pipeline during training (columns `train_*` and `process_*` of the evaluate "
            "stage): wall-clock and CPU time of the whole training run, including its periodic evaluations, "
            "and peak resident memory. Median [min-max] over the runs of a condition. With the batched "
            "backend one process trains all seeds of a condition together: the per-run columns are each "
            "seed's share (process total / seeds per process) and the process columns are the whole batch. "
            "Times are wall-clock on a shared machine (other jobs running beside), so they are upper "
            "bounds.", "",
            T.training_cost(results.training_cost(inp.eval_runs, of_study(inp))), "",
            f"Paper ({paper.COST_CONDITION} on a quad-core i7-4810MQ, {paper.TRAIN_WALL_MINUTES.source}, approx., from "
            f"text): wall {paper.TRAIN_WALL_MINUTES.text('{:g}')} per run, memory "
            f"{paper.TRAIN_MEMORY_MB.text('{:g}')}, CPU {paper.TRAIN_CPU_CORES.text('{:g}')}.", ""]


def _backend_rows(cmp: "pd.DataFrame") -> list[list[str]]:
    rows = []
    for r in cmp.to_dict("records"):
        if r["metric"].startswith("trained"):
            main = f"{int(r['main_k'])}/{int(r['main_n'])}"
            ref = f"{int(r['ref_k'])}/{int(r['ref_n'])}"
            test, shift = f"Fisher exact p = {T.pval(r['p'])}", T.NA
        else:
            digits = 3 if "time" in r["metric"] else 2
            main = (f"{T.num(r['main_median'], digits)} [{T.num(r['main_q25'], digits)}, "
                    f"{T.num(r['main_q75'], digits)}] (n={r['main_n']})")
            ref = (f"{T.num(r['ref_median'], digits)} [{T.num(r['ref_q25'], digits)}, "
                   f"{T.num(r['ref_q75'], digits)}] (n={r['ref_n']})")
            test = f"Mann-Whitney U p = {T.pval(r['p'])}"
            shift = f"{T.num(r['shift'], digits)} {T.interval(r['shift_lo'], r['shift_hi'], digits)}"
        rows.append([r["condition"], r["metric"], main, ref, test, shift])
    return rows


def _backends(inp: ReportInputs, figs: Path, report_dir: Path, dpi: int = figures.DPI) -> list[str]:
    out = ["## Training backends compared (batched vs stable-baselines3)", ""]
    meta = inp.compare_meta
    if meta is None or inp.compare_runs.empty:
        why = ("the backend-compare stage has not run" if meta is None else
               f"no finished reference run under `{meta.get('reference_root')}` (asked for "
               f"{meta.get('n_seeds', 0)} seeds per condition)")
        return out + [f"Not available: {why}. Set `reference.n-seeds` (e.g. 16) and `reference.backend` (the backend "
                      "the main study did *not* use) in `params.yaml` and rerun `dvc repro`: the `train-reference` "
                      "stage trains those HER conditions with that backend and `backend-compare` evaluates them.", ""]
    s = float(meta.get("strength", 1.0))
    cmp = backends.comparison(inp.eval_runs, inp.eval_curves, inp.compare_runs, inp.compare_curves, s)
    tests = backends.checkpoint_tests(inp.eval_curves, inp.compare_curves, s)
    conds = sorted(inp.compare_runs["condition"].unique())
    main_b = results.backend_names(results.cell(inp.eval_runs, conds[0], s)) if conds else "n/a"
    ref_b = results.backend_names(inp.compare_runs)
    path = figures.backend_curves(results.curve_bands(inp.eval_curves), results.curve_bands(inp.compare_curves),
                                  conds, s,
                                  (f"main study ({main_b})", f"reference ({ref_b})"), figs / BACKENDS_FIGURE,
                                  dpi=dpi)
    out += [f"The main study's runs (backend **{main_b}**) against reference runs of the same conditions trained "
            f"with backend **{ref_b}** (`{meta.get('reference_root')}`), {T.pct(s)} force; both evaluated by the "
            "same evaluate-stage code (100 reaches of 7.5 cm targets with each run's evaluation seed). "
            "Values: median [25th, 75th percentile] over runs. Shift: Hodges-Lehmann estimate of main minus "
            "reference with its bootstrap 95 % interval. Two-sided tests; p > 0.05 means no detectable "
            "difference at this n, and the interval bounds the difference the data still allow.", ""]
    counts = inp.compare_runs.groupby("condition").size()
    if (counts < MIN_REFERENCE_SEEDS).any():
        out += [f"> Note: fewer than {MIN_REFERENCE_SEEDS} reference runs for a condition ("
                + ", ".join(f"{c}: {n}" for c, n in counts.items()) + "); the tests have little power.", ""]
    out += [T.markdown(["condition", "metric", f"main ({main_b})", f"reference ({ref_b})", "test", "shift [95 % CI]"],
                       _backend_rows(cmp)), ""]
    cost_rows = []
    for c in conds:
        m, r = results.cell(inp.eval_runs, c, s), results.cell(inp.compare_runs, c, s)
        wm = stats.median_range(results.wall_per_paper_run_min(m))[0]
        wr = stats.median_range(results.wall_per_paper_run_min(r))[0]
        cost_rows.append([c, T.num(wm, 2), T.num(wr, 2), T.num(wr / wm, 1) if wm > 0 else T.NA])  # nan-safe: n/a
    out += ["Training wall time per run, scaled to 100 000 steps (median; batched: the seed's share of its "
            "process), as measured during training under whatever else the machine was running then:", "",
            T.markdown(["condition", f"main ({main_b}) [min]", f"reference ({ref_b}) [min]",
                        "reference / main"], cost_rows), ""]
    out += [_image("backend learning curves", path, report_dir), "",
            "Learning curves, checkpoint by checkpoint (Mann-Whitney U on per-run success at each checkpoint, "
            "Holm-adjusted over the checkpoints of a condition):", ""]
    rows = []
    for c in conds:
        k, m, qmin = backends.curve_verdict(tests, c)
        rows.append([c, f"{k} of {m}", T.pval(qmin)])
    out += [T.markdown(["condition", "checkpoints with Holm p < 0.05", "smallest Holm-adjusted p"], rows), ""]
    return out


def render(inp: ReportInputs, report_path: Path, figures_dir: Path, dpi: int = figures.DPI) -> str:
    """The report's markdown text; writes every figure into ``figures_dir`` as a side effect."""
    report_dir = report_path.parent
    drawn = study_arm(inp)
    body: list[str] = []
    body += _fig1(inp, drawn, figures_dir, report_dir, dpi)
    body += _header(inp, report_dir)
    body += _table_i(inp)
    body += _robustness(inp)
    body += _learning(inp, figures_dir, report_dir, dpi)
    body += _fig5(inp, drawn.params, figures_dir, report_dir, dpi)
    body += _shrink(inp, figures_dir, report_dir, dpi)
    body += _supplementary(inp, figures_dir, report_dir, dpi)
    body += _behaviour(inp)
    body += _extra(inp)
    body += _claims(inp)
    body += why.section(inp, inp.sensitivity_index, figures_dir, report_dir, dpi, detail=False)
    if inp.sensitivity_index and inp.sensitivity_index.get("studies"):
        body += ["Every row of every reading, with its interval and test: `why.md` of the readings study "
                 "(published: `sensitivity/why.md` beside this report).", ""]
    body += _cost(inp)
    body += _backends(inp, figures_dir, report_dir, dpi)
    head = ["# Reproduction report: Crowder, Abreu & Kirsch (2021), HER for a 6-muscle arm", ""]
    head += _warning(inp)
    head += _findings(inp)
    head += [f"Paper: {paper.CITATION}.", "",
             "Generated by `python -m armrepro.stages.report` from the stage tables next to this file "
             f"(`{_rel(under(tables.EVAL_DIR, inp.outputs), report_dir)}/`, "
             f"`{_rel(under(tables.SHRINK_DIR, inp.outputs), report_dir)}/`, "
             f"`{_rel(under(tables.COACT_DIR, inp.outputs), report_dir)}/`); no number is typed in by hand. "
             "Every value from the paper comes from `armrepro/report/paper.py` and is labelled **paper** "
             "with its table, figure or section; **≈** marks values the paper states only approximately "
             "in its text. Force = maximum muscle force as % of able-bodied.", "",
             "Contents: what this reproduction finds · Fig 1 (the arm model) · run set · Table I · how robust 'trained' is · Figs 3-4 (learning curves) · Fig 5 (example reaches) · Figs 6-7 "
             "(smaller targets) · Supplementary Figs 1-3 (activations, coactivation) · what the final controllers do (§IV.A) · extra training (§IV.A) · the paper's "
             "claims · why our numbers differ (the readings measured) · training cost · training backends compared.", ""]
    return "\n".join(head + body).rstrip() + "\n"


def write_report(inp: ReportInputs, report_path: Path | None = None, figures_dir: Path | None = None,
                 dpi: int = figures.DPI, figures_link: Path | None = None) -> Path:
    """Write the figures and ``report.md`` (default: under ``inp.outputs``); returns the report path.

    ``figures_link``: the directory the report's image links point to, when the figures are written
    elsewhere first (a temporary directory renamed to ``figures_link`` afterwards).
    """
    report_path = report_path or under(tables.REPORT, inp.outputs)
    figures_dir = figures_dir or under(tables.FIGURES, inp.outputs)
    figures_dir.mkdir(parents=True, exist_ok=True)
    text = render(inp, report_path, figures_dir, dpi)
    if figures_link is not None:
        written, final = (_rel(d, report_path.parent) for d in (figures_dir, figures_link))
        text = text.replace(f"]({written}/", f"]({final}/")
    report_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = report_path.with_name(report_path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, report_path)
    return report_path

