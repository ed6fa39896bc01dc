"""Report stage: every table and figure of the paper into ``<study>/report.md`` + ``<study>/figures/``.

The study root is ``outputs/<profile>/<backend>[/<variant>]``. Reads the tables of the evaluate,
shrink_target and coactivation stages there (paths in :mod:`armrepro.publish.tables`, relative to
the study root) and their ``meta.json``. Exits non-zero
when a table is missing, or when the stages ran on a partial set of runs and ``--allow-partial``
was not given (with it, the report carries a warning at its top listing the missing runs), and
when an example-reach log is unreadable and ``--allow-bad-inputs`` was not given. Runs the stages
skipped for unreadable inputs (their meta.json ``bad_inputs``) are listed at the report's top.
``report.md`` and ``figures/`` are replaced only when the report is complete.

    python -m armrepro.stages.report [--profile quick] [--backend batched] [--study DIR] [--allow-partial] [--dpi N]   # defaults: params.yaml
"""

from __future__ import annotations

import sys

from armrepro.publish import tables
from armrepro.report.document import check_example_logs, write_report
from armrepro.report.inputs import MissingInputError, bad_inputs, load, missing_runs, partial_reasons, under
from armrepro.stages.common import add_allow_bad_inputs, add_study_args, add_study_dir_arg, study_of
from armrepro.stages.defaults import StageParser
from armrepro.stages.staging import staged

EXIT_MISSING_TABLE = 2
EXIT_PARTIAL = 3
EXIT_BAD_INPUT = 4


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (0 = report written)."""
    ap = StageParser("python -m armrepro.stages.report", __doc__.split("\n\n")[0], ("profile", "pipeline", "report"),
                     argv)
    sens_root = ap.section_value("sensitivity", "root") or "outputs/sensitivity"
    add_study_args(ap)
    add_study_dir_arg(ap)
    ap.add_param("--allow-partial", action="store_true",
                 help="write the report even if runs are missing (it then says so at its top)")
    ap.add_param("--keep-stale", action="store_true",
                 help="(the pipeline's flag) stale runs the stages accepted are labelled at the report's top")
    add_allow_bad_inputs(ap)
    ap.add_param("--dpi", type=int, help="figure resolution (PNG dots per inch)")
    ap.add_argument("--sensitivity-root", default=sens_root,
                    help="the sensitivity stage's outputs root (its <profile>/<backend>/index.json feeds the section "
                         f"'Why our numbers differ') (default: {sens_root}, from params.yaml sensitivity.root)")
    a = ap.parse_args(argv)
    if a.dpi < 20:
        ap.error("--dpi must be at least 20")
    try:
        inp = load(study_of(a, "report"))
    except MissingInputError as exc:
        print(f"report: {exc}", file=sys.stderr)
        return EXIT_MISSING_TABLE
    from armrepro.report.why import INDEX_FILE, read_index
    from armrepro.stages.common import study_root

    inp.sensitivity_index = read_index(study_root(a.sensitivity_root, a.profile, a.study_backend) / INDEX_FILE)
    reasons = partial_reasons(inp)
    if reasons and not a.allow_partial:
        miss = missing_runs(inp)
        listing = "".join(f"\n  {m}" for m in miss[:50]) + ("\n  ..." if len(miss) > 50 else "")
        print("report: the run set is partial:\n  " + "\n  ".join(reasons)
              + (f"\nmissing runs ({len(miss)}):{listing}" if miss else "")
              + "\nTrain and evaluate the missing runs, or pass --allow-partial for a report that says it is "
                "partial.", file=sys.stderr)
        return EXIT_PARTIAL
    found = check_example_logs(inp)
    if found and not a.allow_bad_inputs:
        b, more = found[0], len(found) - 1
        print(f"report: unreadable input of run {b['run']}:\n  {b['file']}: {b['reason']}"
              + (f"\n  (and {more} more)" if more else "")
              + "\nRe-evaluate the run (python -m armrepro.stages.evaluate), or pass --allow-bad-inputs "
                "(pipeline.allow-bad-inputs) for a report that lists it at its top.", file=sys.stderr)
        return EXIT_BAD_INPUT
    report, figs = under(tables.REPORT, inp.outputs), under(tables.FIGURES, inp.outputs)
    with staged(report, figs) as (tmp_report, tmp_figs):
        write_report(inp, tmp_report, tmp_figs, dpi=a.dpi, figures_link=figs)
    bad = bad_inputs(inp)
    print(f"report: wrote {report}" + (" (PARTIAL run set: see the warning at its top)" if reasons else "")
          + (f" ({len(bad)} unreadable inputs skipped: listed at its top)" if bad else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
