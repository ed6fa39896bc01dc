"""Report stage: every table and figure of the paper into ``<study>/report.md`` + ``<study>/figures/``.

The study root is ``outputs/<profile>/<backend>[/<variant>]``. Reads the tables of the evaluate,
shrink_target and coactivation stages there (paths in :mod:`armrepro.tables`, relative to
the study root) and their ``meta.json``. Exits non-zero
when a table is missing, or when the stages ran on a partial set of runs and ``--allow-partial``
was not given (with it, the report carries a warning at its top listing the missing runs).

    python -m armrepro.stages.report [--profile quick] [--backend sb3] [--allow-partial] [--dpi N]   # defaults: params.yaml
"""

from __future__ import annotations

import sys

from armrepro.report.document import write_report
from armrepro.report.inputs import MissingInputError, load, missing_runs, partial_reasons
from armrepro.stages.common import add_study_args, add_study_dir_arg, study_of
from armrepro.stages.defaults import StageParser

EXIT_MISSING_TABLE = 2
EXIT_PARTIAL = 3


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (0 = report written)."""
    ap = StageParser("python -m armrepro.stages.report", __doc__.split("\n\n")[0], ("profile", "pipeline", "report"),
                     argv)
    add_study_args(ap)
    add_study_dir_arg(ap)
    ap.add_param("--allow-partial", action="store_true",
                 help="write the report even if runs are missing (it then says so at its top)")
    ap.add_param("--keep-stale", action="store_true",
                 help="(the pipeline's flag) stale runs the stages accepted are labelled at the report's top")
    ap.add_param("--dpi", type=int, help="figure resolution (PNG dots per inch)")
    a = ap.parse_args(argv)
    if a.dpi < 20:
        ap.error("--dpi must be at least 20")
    try:
        inp = load(study_of(a))
    except MissingInputError as exc:
        print(f"report: {exc}", file=sys.stderr)
        return EXIT_MISSING_TABLE
    reasons = partial_reasons(inp)
    if reasons and not a.allow_partial:
        miss = missing_runs(inp)
        listing = "".join(f"\n  {m}" for m in miss[:50]) + ("\n  ..." if len(miss) > 50 else "")
        print("report: the run set is partial:\n  " + "\n  ".join(reasons)
              + (f"\nmissing runs ({len(miss)}):{listing}" if miss else "")
              + "\nTrain and evaluate the missing runs, or pass --allow-partial for a report that says it is "
                "partial.", file=sys.stderr)
        return EXIT_PARTIAL
    path = write_report(inp, dpi=a.dpi)
    print(f"report: wrote {path}" + (" (PARTIAL run set: see the warning at its top)" if reasons else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
