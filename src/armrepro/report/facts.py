"""Named counts of the published results, computed from the committed tables, and the prose that quotes them.

A document (README.md, docs/*.md) quotes a published count through a marker,

    <!--fact:main.table_i.DDPG-HER.100-->25/32<!--/fact-->

which renders as the bare value. ``check`` lists every marker whose value is not the one the tables give (the
test suite runs it over README.md and docs/), ``fill`` rewrites them (``python -m armrepro.report.facts --fill
README.md docs/fidelity.md`` after a publish). Keys:

* ``main.table_i.<condition>.<force>`` — trained k/n (force: 100 or 50); ``main.success.<condition>.<force>`` —
  median final success; ``main.ttt.<condition>.<force>`` — median final time to target [s];
* ``main.claims.agree`` / ``.differ`` / ``.na`` — the claims table's verdict counts;
* ``finding.<key>`` — the verdict of a headline finding (:mod:`armrepro.report.findings`);
* ``compare.<metric>.<algo>.<force>`` — the verdict of a HER-vs-no-HER comparison (metric: trained, success,
  plateau);
* ``study.<name>.table_i.<condition>.<force>``, ``study.<name>.success.<condition>.<force>``,
  ``study.<name>.ttt.<condition>.<force>`` — the same for a readings study (``results/<profile>/sensitivity/``);
* ``moves.<name>.toward`` / ``.away`` / ``.tested`` — rows a reading moves toward / away from the paper
  (:mod:`armrepro.report.effects`);
* ``backend.<condition>.trained`` / ``.trained_p`` / ``.success_p`` / ``.n_ref`` — the backend comparison
  (:mod:`armrepro.report.backends`);
* ``factorial.<condition>.<force>.restore`` / ``.n_seeds`` / ``.did_success`` / ``.did_trained``,
  ``factorial.default`` — the paper-literal factorial (:mod:`armrepro.report.factorial`);
* ``diagnosis.*`` — why DDPG-HER fails in some seeds, from ``<results>/ddpg_her_failure/``
  (:mod:`armrepro.diagnosis.facts`).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Iterable
from pathlib import Path

from armrepro.report import claims, comparisons, effects, findings, inputs, results, why
from armrepro.report.inputs import ReportInputs
from armrepro.report.tables import num

MARKER = re.compile(r"<!--fact:([A-Za-z0-9_.+\- ]+?)-->(.*?)<!--/fact-->", re.S)
DIAGNOSIS_DIR = "ddpg_her_failure"  # the diagnosis tables (python -m armrepro.diagnosis) under a results directory
_METRIC_KEY = {"trained": "trained", "final success": "success", "plateau": "plateau"}


def force_key(strength: float) -> str:
    """'100' for 1.0, '50' for 0.5."""
    return f"{100 * float(strength):g}"


def study_facts(prefix: str, inp: ReportInputs) -> dict[str, str]:
    """Table I counts, median final success and time to target of one study, under ``prefix``."""
    out = {}
    for r in results.table_i(inp.eval_runs).itertuples(index=False):
        if r.n:
            out[f"{prefix}.table_i.{r.condition}.{force_key(r.strength)}"] = f"{r.k}/{r.n}"
    for r in results.final_summary(inp.eval_runs, inp.eval_curves).itertuples(index=False):
        if r.n:
            out[f"{prefix}.success.{r.condition}.{force_key(r.strength)}"] = num(r.success_median)
            out[f"{prefix}.ttt.{r.condition}.{force_key(r.strength)}"] = num(r.ttt_median)
    return out


def backend_facts(inp: ReportInputs) -> dict[str, str]:
    """The backend comparison: ``backend.<condition>.trained`` ("k/n main, k/n reference"), ``.trained_p``
    (Fisher), ``.success_p`` (Mann-Whitney on final success), ``.n_ref``; {} without reference runs."""
    from armrepro.report import backends
    from armrepro.report.tables import pval

    if inp.compare_runs.empty:
        return {}
    s = float((inp.compare_meta or {}).get("strength", 1.0))
    cmp = backends.comparison(inp.eval_runs, inp.eval_curves, inp.compare_runs, inp.compare_curves, s)
    out = {}
    for r in cmp.itertuples(index=False):
        key = f"backend.{r.condition}"
        if r.metric.startswith("trained"):
            out[f"{key}.trained"] = f"{int(r.main_k)}/{int(r.main_n)}, {int(r.ref_k)}/{int(r.ref_n)}"
            out[f"{key}.trained_p"] = pval(r.p)
            out[f"{key}.n_ref"] = str(int(r.ref_n))
        elif r.metric == "final fraction success":
            out[f"{key}.success_p"] = pval(r.p)
    return out


def main_facts(inp: ReportInputs) -> dict[str, str]:
    """Every ``main.*``, ``finding.*``, ``compare.*`` and ``backend.*`` fact of the main study."""
    out = study_facts("main", inp) | backend_facts(inp)
    counts = claims.summary_counts(claims.evaluate_claims(inp))
    out |= {"main.claims.agree": str(int(counts[claims.AGREES])), "main.claims.differ": str(int(counts[claims.DIFFERS])),
            "main.claims.na": str(int(counts[claims.NA]))}
    out |= {f"finding.{f.key}": f.verdict for f in findings.compute(inp)}
    for c in comparisons.compare(inp.eval_runs, inp.eval_curves):
        out[f"compare.{_METRIC_KEY[c.metric]}.{c.algo}.{force_key(c.strength)}"] = c.verdict
    return out


def compute(results_dir: Path, keys: Iterable[str] | None = None) -> dict[str, str]:
    """The facts of the results published in ``results_dir`` (only the studies that ``keys`` name, when given)."""
    from armrepro.diagnosis import facts as diagnosis_facts

    main = inputs.load(results_dir)
    out = main_facts(main) | diagnosis_facts.compute(Path(results_dir) / DIAGNOSIS_DIR)
    index = why.read_index(Path(results_dir) / "sensitivity" / why.INDEX_FILE)
    wanted = None if keys is None else {k.split(".")[1] for k in keys if k.startswith(("study.", "moves."))}
    for st in (index or {}).get("studies", []):
        name = str(st["name"])
        if wanted is not None and name not in wanted:
            continue
        inp = why.load_study(why.study_dir(st, index))
        out |= study_facts(f"study.{name}", inp)
        effs = effects.reading_effects(main, inp)
        out |= {f"moves.{name}.toward": str(sum(e.move == effects.TOWARD for e in effs)),
                f"moves.{name}.away": str(sum(e.move == effects.AWAY for e in effs)),
                f"moves.{name}.tested": str(len(effs))}
    if keys is None or any(k.startswith("factorial.") for k in keys):
        out |= factorial_facts(main, index)
    return out


def factorial_facts(main: ReportInputs, index: dict | None) -> dict[str, str]:
    """``factorial.<condition>.<force>.restore`` / ``.n_seeds`` / ``.did_success`` / ``.did_trained`` and
    ``factorial.default`` (met / stopped) of the paper-literal factorial (:mod:`armrepro.report.factorial`)."""
    from armrepro.report import factorial

    fx = factorial.compute(main, index, why.load_study, why.study_dir)
    if isinstance(fx, str):
        return {}
    out = {"factorial.default": "met" if fx.default_met else "stopped"}
    for x, v in zip(fx.rows, fx.verdicts):
        where = f"factorial.{x.condition}.{force_key(x.strength)}"
        out |= {f"{where}.restore": v, f"{where}.n_seeds": str(x.n_seeds),
                f"{where}.did_success": num(x.did_success[0]), f"{where}.did_trained": num(x.did_trained[0])}
    return out


def markers(text: str) -> list[tuple[str, str]]:
    """(key, quoted value) of every fact marker in ``text``."""
    return [(m.group(1).strip(), m.group(2)) for m in MARKER.finditer(text)]


def check(paths: Iterable[Path], results_dir: Path) -> list[str]:
    """One line per marker that is unknown or whose value differs from the tables' (empty: all agree)."""
    found = {Path(p): markers(Path(p).read_text(encoding="utf-8")) for p in paths}
    facts = compute(results_dir, [k for ms in found.values() for k, _ in ms])
    bad = []
    for p, ms in found.items():
        for key, value in ms:
            if key not in facts:
                bad.append(f"{p}: unknown fact {key!r}")
            elif value != facts[key]:
                bad.append(f"{p}: {key} is quoted as {value!r}, the tables give {facts[key]!r}")
    return bad


def fill(paths: Iterable[Path], results_dir: Path) -> int:
    """Rewrite every known marker of ``paths`` to the tables' value; returns how many changed."""
    paths = [Path(p) for p in paths]
    facts = compute(results_dir, [k for p in paths for k, _ in markers(p.read_text(encoding="utf-8"))])
    changed = 0

    def sub(m: re.Match[str]) -> str:
        nonlocal changed
        key = m.group(1).strip()
        if key in facts and m.group(2) != facts[key]:
            changed += 1
            return f"<!--fact:{key}-->{facts[key]}<!--/fact-->"
        return m.group(0)

    for p in paths:
        p.write_text(MARKER.sub(sub, p.read_text(encoding="utf-8")), encoding="utf-8")
    return changed


def main(argv: list[str] | None = None) -> int:
    """Command line: check (default) or fill the fact markers of documents; exit 1 when a check fails."""
    ap = argparse.ArgumentParser(prog="python -m armrepro.report.facts", description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", type=Path, help="documents with fact markers (README.md docs/*.md)")
    ap.add_argument("--results", type=Path, default=Path("results/paper"), help="published results directory")
    ap.add_argument("--fill", action="store_true", help="rewrite the markers to the tables' values")
    a = ap.parse_args(argv)
    missing = [p for p in [*a.files, a.results] if not p.exists()]
    if missing:
        print(f"facts: not found: {', '.join(map(str, missing))}", file=sys.stderr)
        return 1
    if a.fill:
        print(f"facts: {fill(a.files, a.results)} markers rewritten")
        return 0
    bad = check(a.files, a.results)
    for line in bad:
        print(line, file=sys.stderr)
    print(f"facts: {len(bad)} markers disagree with {a.results}" if bad else "facts: every marker agrees")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["DIAGNOSIS_DIR", "MARKER", "backend_facts", "check", "compute", "fill", "force_key", "main_facts", "markers", "study_facts"]
