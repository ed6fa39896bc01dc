"""Publish a finished study's results into ``results/<profile>/``: what gets committed, stamped.

    python -m armrepro.publish [--profile paper] [--backend batched] [--dest results] [--readme README.md]

Copies the study's ``report.md``, its ``figures/`` and every stage table (CSV, gzipped above 256 KiB, and
meta.json, each up to ``--max-table-mb``; no MCAP logs, runs or models) into ``<dest>/<profile>/`` in the same
layout, so the report's links keep working; the sensitivity study's tables go to
``<dest>/<profile>/sensitivity/<study>/``. ``STAMP.md`` (and ``stamp.json``) records what produced
them: git commit, profile, backend, the code fingerprint of the runs, machine and date. With
``--readme`` the block between ``<!-- results:begin -->`` and ``<!-- results:end -->`` of that
file gets the headline Table I and the link.

It refuses (exit 1, saying why) when the study is partial or holds stale runs, when a run of the study is
being trained now (its run lock is held: ``armrepro.runs.lock``), when the runs were
trained by other code than the current one, when the working tree has uncommitted changes to
the code or configuration (the stamp's commit would then not be the code that ran), or when
params.yaml names another profile, or when the runs recorded an uncommitted tree (``<commit>-dirty``) and
their code fingerprint is not that of the clean commit ``--code-commit`` (default HEAD; when it is, the stamp
names that commit and says how it was matched): the published results are always those of a full run of the
code at the stamped commit. ``--allow-dirty`` overrides the last two, and the stamp then says so first.
``--rerender`` renders the published report again from its committed tables (no runs needed). The parameters may differ from the committed params.yaml (``dvc exp
run -S profile=paper`` edits it in place): params.yaml and dvc.lock are copied beside the results
and the stamp lists every changed key.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from armrepro.publish import tables
from armrepro.runs.equivalence import same_code

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
SENSITIVITY_DIR = "sensitivity"  # the readings study's tables, under results/<profile>/
CODE_PATHS = ("src", "conf", "dvc.yaml", "pyproject.toml")
#: the pipeline's parameters as they ran (``dvc exp run -S`` edits params.yaml in place) and DVC's record
#: of every stage's inputs, outputs and parameters: copied beside the results, their changes stamped
RUN_RECORDS = ("params.yaml", "dvc.lock")
GZIP_ABOVE = 256 * 2**10  # bytes: larger CSV tables are committed gzipped (the report reads both)
STAGE_DIRS = ("eval", "shrink_target", "coactivation", "behaviour", "extra_training", "robustness",
              "backend_compare")


#: how the note on Fig 5 kept from an earlier rendering begins (one note, however often it is rendered)
KEPT_NOTE_START = "_Fig 5 and this table are"

def machine() -> dict[str, Any]:
    """CPU model, logical cores, memory [GiB] and OS of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": mem, "os": platform.platform()}


def git_state(repo: Path) -> tuple[str | None, list[str]]:
    """(HEAD commit or None, paths of the code and configuration with uncommitted changes)."""
    def run(*args: str) -> str:
        return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10,
                              check=False).stdout
    commit = run("rev-parse", "HEAD").strip() or None
    dirty = [line[3:] for line in run("status", "--porcelain", "--", *CODE_PATHS).splitlines() if line.strip()]
    return commit, dirty


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def params_changes(repo: Path, params: Path) -> dict[str, list[Any]]:
    """Keys of ``params`` whose value differs from the committed params.yaml: {key: [committed, as run]}."""
    import yaml

    committed = subprocess.run(["git", "-C", str(repo), "show", f"HEAD:{params.name}"], capture_output=True,
                               text=True, timeout=10, check=False).stdout
    old, new = _flat(yaml.safe_load(committed) or {}), _flat(yaml.safe_load(params.read_text()) or {})
    return {k: [old.get(k), new.get(k)] for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)}


def problems(study: Path, eval_meta: dict[str, Any], fingerprint: str, dirty: list[str],
             need_report: bool = True) -> list[str]:
    """Why the study cannot be published as a full run of the current code (empty: it can)."""
    out = []
    if need_report and not (study / "report.md").is_file():
        out.append(f"{study / 'report.md'} not found: run the pipeline first (dvc repro)")
    if eval_meta.get("partial") or eval_meta.get("missing_runs"):
        out.append(f"the study is partial ({len(eval_meta.get('missing_runs') or [])} runs missing)")
    if eval_meta.get("stale_runs"):
        out.append(f"{len(eval_meta['stale_runs'])} runs are stale (trained by older code)")
    if eval_meta.get("n_bad_inputs"):
        out.append(f"{eval_meta['n_bad_inputs']} runs were skipped for unreadable inputs")
    if eval_meta.get("code_fingerprint") is not None and not same_code(eval_meta.get("code_fingerprint"), fingerprint):
        out.append(f"the runs were evaluated with code {eval_meta.get('code_fingerprint')}, the current code is "
                   f"{fingerprint}: rerun the pipeline")
    if dirty:
        out.append("uncommitted changes to code or configuration: " + ", ".join(dirty[:10]))
    return out


def copy_tables(src: Path, dst: Path, max_bytes: int, gzip_above: int = GZIP_ABOVE,
                only: tuple[str, ...] = STAGE_DIRS) -> list[str]:
    """Copy the small CSV and JSON tables of the stage directories under ``src``; returns what was left out.

    A CSV larger than ``gzip_above`` bytes is written gzipped (``<name>.csv.gz``, byte-identical for identical
    content: no timestamp), which the report reads as the CSV; a table still above ``max_bytes`` is left out.
    """
    left = []
    for d in only:
        if not (src / d).is_dir():
            continue
        for f in sorted((src / d).rglob("*")):
            if not f.is_file() or f.suffix not in (".csv", ".json") or "logs" in f.relative_to(src).parts:
                continue
            rel = f.relative_to(src)
            why = tables.write_published(dst / rel, f.read_bytes(), gzip_above, max_bytes)
            if why:
                left.append(f"{rel} ({why})")
    return left


def _extra_runs(study: Path) -> int:
    """Controllers the study's extra-training stage trained on (0 when it did not run)."""
    meta = study / "extra_training" / "meta.json"
    return int(json.loads(meta.read_text()).get("n_runs", 0)) if meta.is_file() else 0


def provenance_lines(stamp: dict[str, Any], changes: dict[str, list[Any]], left: list[str],
                     records: tuple[str, str] = RUN_RECORDS) -> list[str]:
    """The stamp's lines on the machine, the date, the parameters as run (``records``: the names of its
    params.yaml and dvc.lock copies), how to regenerate, what was left out."""
    m = stamp["machine"]
    return [f"- machine: {m['cpu']}, {m['cores']} logical cores, {m['memory_gib']} GiB, {m['os']}",
            f"- date: {stamp['date']}",
            f"- parameters as run: `{records[0]}` here (DVC's record of every stage: `{records[1]}`); changed from the "
            "committed params.yaml: " + (", ".join(f"`{k}` {v[0]!r} → {v[1]!r}" for k, v in changes.items())
                                         or "nothing"),
            f"- regenerate: `{stamp['regenerate']}`",
            "- not copied (too large; in the study's outputs): " + (", ".join(left) or "nothing")]


def fresh_tmp(dest: Path) -> Path:
    """An empty directory beside ``dest`` to build the results in (``swap_in`` then replaces ``dest`` by it)."""
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    return tmp


def swap_in(tmp: Path, dest: Path) -> None:
    """Replace ``dest`` by the finished ``tmp`` directory."""
    shutil.rmtree(dest, ignore_errors=True)
    os.replace(tmp, dest)


def readme_block(profile: str, rel_dest: str, stamp: dict[str, Any], table_i: str,
                 sens_stamp: dict[str, Any] | None = None, verdicts: list[str] | None = None) -> str:
    """The README's results block: the verdicts (the report's findings), the stamp line, Table I, the readings."""
    m = stamp["machine"]
    studies = stamp["sensitivity_studies"]
    lines = [BEGIN]
    if verdicts:
        lines += [f"**What the {profile} profile finds** (the report's first section, where each verdict's test is "
                  "given):", "", *verdicts, ""]
    lines += [
        f"**Results of the {profile} profile** ([report]({rel_dest}/report.md), [stamp]({rel_dest}/STAMP.md)): "
        f"{stamp['n_runs']} runs, backend {stamp['backend']}, code at commit `{(stamp['git_commit'] or '?')[:12]}`, "
        f"{m['cpu']} ({m['cores']} cores), {stamp['date'][:10]}; readings studies: "
        f"{', '.join(studies) or ('published separately, below' if sens_stamp else 'none yet')}; "
        f"extra training (§IV.A): {stamp.get('extra_training_runs') or 'not yet run'}"
        f"{' controllers' if stamp.get('extra_training_runs') else ''}. Table I, fraction of controllers trained, "
        "ours (the paper's):", "", table_i, ""]
    if sens_stamp:
        sm = sens_stamp["machine"]
        lines += [f"**Readings measured** ([why our numbers differ]({rel_dest}/{SENSITIVITY_DIR}/why.md), "
                  f"[stamp]({rel_dest}/{SENSITIVITY_DIR}/STAMP.md)): {', '.join(sens_stamp['studies'])}; "
                  f"{sens_stamp['n_runs']} study runs (a run a reading shares with the baseline counts in each), "
                  + ("; ".join(f"{', '.join(p['studies'])}: code at commit `{str(p['git_commit'])[:12]}`, "
                               f"{p['machine']['cpu']} ({p['machine']['cores']} cores), {str(p['date'])[:10]}"
                               for p in sens_stamp["passes"]) if sens_stamp.get("passes") else
                     f"code at commit `{(sens_stamp['git_commit'] or '?')[:12]}`, {sm['cpu']} ({sm['cores']} cores), "
                     f"{sens_stamp['date'][:10]}") + ".", ""]
    return "\n".join([*lines, END])


def replace_block(text: str, block: str) -> str:
    """``text`` with the marked results block replaced (appended when absent)."""
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        return head + block + rest.split(END, 1)[1]
    return text.rstrip() + "\n\n" + block + "\n"


def runs_being_written(trees: list[Path]) -> list[str]:
    """The problem (one entry, or none) of runs under ``trees`` that a process is training now, naming them."""
    from armrepro.runs.lock import describe_held, locked_runs

    held = [(rd, h) for t in trees for rd, h in locked_runs(t)]
    if not held:
        return []
    lines = [describe_held(rd.as_posix(), h) for rd, h in held[:10]] + (["..."] if len(held) > 10 else [])
    return [f"{len(held)} run(s) are being trained now, so the tables may not hold their final results: wait for "
            "the training to end and rerun the pipeline:\n    " + "\n    ".join(lines)]


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    ap = argparse.ArgumentParser(prog="python -m armrepro.publish", description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--backend", default="batched")
    ap.add_argument("--outputs", default="outputs", help="outputs root of the study")
    ap.add_argument("--sensitivity-root", default="outputs/sensitivity")
    ap.add_argument("--dest", default="results", help="results root (committed)")
    ap.add_argument("--readme", default=None, help="README whose results block gets Table I (e.g. README.md)")
    ap.add_argument("--max-table-mb", type=float, default=2.0)
    ap.add_argument("--allow-dirty", action="store_true", help="publish despite uncommitted code changes (stamped)")
    ap.add_argument("--sensitivity-only", action="store_true",
                    help="publish only the readings study into <dest>/<profile>/sensitivity/, beside the main study "
                         "already published there (which must come from runs of the same code)")
    ap.add_argument("--merge", action="store_true",
                    help="with --sensitivity-only: add this stage run's studies to the readings study already "
                         "published (same code; a study of the same name or directory is replaced)")
    ap.add_argument("--rerender", action="store_true",
                    help="render report.md and sensitivity/why.md of the published results again from their committed "
                         "tables with the current report code (no runs needed), after checking that the runs' code "
                         "fingerprint is that of the clean commit --code-commit")
    ap.add_argument("--stage-from", default=None, metavar="STUDY",
                    help="with --rerender: take the tables of the stages --stage (e.g. backend_compare) from this "
                         "study's outputs (e.g. outputs/paper/batched) before rendering; the stamp records it")
    ap.add_argument("--stage", action="append", default=[], choices=STAGE_DIRS,
                    help="with --stage-from: a stage whose tables are taken (repeatable)")
    ap.add_argument("--code-commit", default="HEAD",
                    help="the clean commit whose source must give the runs' code fingerprint, for --rerender and for "
                         "runs that recorded an uncommitted tree (default: HEAD)")
    a = ap.parse_args(argv)
    if a.rerender:
        return rerender(a)
    if a.merge and not a.sensitivity_only:
        ap.error("--merge adds a readings study to a published one: it needs --sensitivity-only")
    if a.sensitivity_only:
        return publish_sensitivity(a)

    import pandas as pd
    import yaml

    from armrepro.report import results as R
    from armrepro.report import tables as T
    from armrepro.report.inputs import normalize
    from armrepro.runs.identity import code_fingerprint, library_versions

    study = Path(a.outputs) / a.profile / a.backend
    meta_path = study / "eval" / "meta.json"
    eval_meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    commit, dirty = git_state(Path.cwd())
    fp = code_fingerprint()["id"]
    why = problems(study, eval_meta, fp, [] if a.allow_dirty else dirty)
    why += runs_being_written([Path(a.outputs) / "runs" / a.profile / a.backend,
                               Path(a.sensitivity_root) / a.profile / a.backend])
    matched = None  # how the code of runs trained from an uncommitted tree was matched to a clean commit
    recorded = str(eval_meta.get("git_commit") or "")
    if recorded.endswith("-dirty") and not a.allow_dirty:
        cfp, sha = commit_fingerprint(Path.cwd(), a.code_commit)
        if cfp is not None and same_code(cfp, eval_meta.get("code_fingerprint")):
            matched = (sha, f"code fingerprint `{cfp}` recomputed from commit {sha[:12]}'s source and the installed "
                            "libraries")
        else:
            why.append(f"the runs were trained from an uncommitted tree ({recorded}), and their code fingerprint "
                       f"{eval_meta.get('code_fingerprint')} is not that of commit {a.code_commit} ({cfp or sha}): name "
                       "the clean commit that holds their code with --code-commit, or pass --allow-dirty (stamped)")
    params = Path("params.yaml")
    changes = params_changes(Path.cwd(), params) if params.is_file() else {}
    ran = (yaml.safe_load(params.read_text()) or {}).get("profile") if params.is_file() else a.profile
    if ran != a.profile:
        why.append(f"params.yaml says profile {ran!r}, not {a.profile!r}: publish with the params.yaml "
                   "the study ran with (e.g. after `dvc exp run -S profile=paper`)")
    if not eval_meta:
        why.insert(0, f"{meta_path} not found: run the pipeline first (dvc repro)")
    if why:
        print("publish: refused:\n  " + "\n  ".join(why), file=sys.stderr)
        return 1
    dest = Path(a.dest) / a.profile
    tmp = fresh_tmp(dest)
    shutil.copy2(study / "report.md", tmp / "report.md")
    if (study / "figures").is_dir():
        shutil.copytree(study / "figures", tmp / "figures")
    left = copy_tables(study, tmp, int(a.max_table_mb * 2**20))
    for f in RUN_RECORDS:
        if Path(f).is_file():
            shutil.copy2(f, tmp / f)
    index_path = Path(a.sensitivity_root) / a.profile / a.backend / "index.json"
    index = json.loads(index_path.read_text()) if index_path.is_file() else None
    sens = []
    if index and index.get("studies"):
        (tmp / "sensitivity").mkdir()
        shutil.copy2(index_path, tmp / "sensitivity" / "index.json")
        for st in index["studies"]:
            left += copy_tables(Path(st["study"]), tmp / "sensitivity" / st["name"], int(a.max_table_mb * 2**20))
            sens.append(st["name"])
    kept = dest / SENSITIVITY_DIR / "stamp.json"
    sens_stamp = json.loads(kept.read_text()) if not sens and kept.is_file() else None
    if sens_stamp is not None and same_code(sens_stamp.get("code_fingerprint"), fp):
        # a readings study published on its own (--sensitivity-only) of the same code stays beside the main study
        shutil.copytree(dest / SENSITIVITY_DIR, tmp / SENSITIVITY_DIR)
    else:
        sens_stamp = None
    runs = normalize(pd.read_csv(study / "eval" / "runs.csv"))
    stamp = {"git_commit": matched[0] if matched else (commit or "?") + ("-dirty" if dirty else ""),
             **({"runs_git_commit": recorded, "code_commit_matched": matched[1]} if matched else {}),
             **({"allow_dirty": True} if a.allow_dirty and (dirty or recorded.endswith("-dirty")) else {}),
             "profile": a.profile,
             "backend": a.backend, "n_runs": int(len(runs)), "code_fingerprint": fp,
             "runs_code_fingerprint": eval_meta.get("code_fingerprint"),
             "machine": machine(), "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
             "versions": library_versions(), "sensitivity_studies": sens, "left_out": left,
             "params_changed": changes, "extra_training_runs": _extra_runs(study),
             "regenerate": f"cp {dest.as_posix()}/params.yaml params.yaml && dvc repro && python -m armrepro.publish "
                           f"--profile {a.profile} --backend {a.backend} --readme README.md"}
    (tmp / "stamp.json").write_text(json.dumps(stamp, indent=2, sort_keys=True))
    (tmp / "STAMP.md").write_text("\n".join([
        f"# Results: {a.profile} profile, {a.backend} backend", "",
        *(["- **published with --allow-dirty: the code that produced these results is not a commit's**"]
          if stamp.get("allow_dirty") else []),
        f"- produced by the code at commit `{stamp['git_commit']}` (runs' code fingerprint "
        f"`{stamp['runs_code_fingerprint']}`)"
        + (f"; the runs recorded `{recorded}`, matched by the {matched[1]}" if matched else ""),
        f"- {stamp['n_runs']} runs; sensitivity studies: {', '.join(sens) or 'none'}; extra-training controllers: "
        f"{stamp['extra_training_runs']}",
        *provenance_lines(stamp, changes, left), ""]))
    if sens_stamp is not None:
        # the kept readings study's why.md is computed again, its main-study column from this main study
        from armrepro.report import inputs as I

        sdir = tmp / SENSITIVITY_DIR
        sindex = json.loads((sdir / "index.json").read_text())
        local = {**sindex, "studies": [{**st, "study": str(sdir / st["name"])} for st in sindex["studies"]]}
        write_readings(sdir, sens_stamp, local, I.load(tmp), dest, stamp["git_commit"], stamp["git_commit"])
    swap_in(tmp, dest)
    if a.readme:
        readme = Path(a.readme)
        block = readme_block(a.profile, dest.as_posix(), stamp, T.table_i_grid(R.table_i(runs)), sens_stamp,
                             findings_lines(dest))
        readme.write_text(replace_block(readme.read_text(), block))
    print(f"publish: {study} -> {dest} ({stamp['n_runs']} runs, commit {stamp['git_commit'][:12]})")
    return 0


def sensitivity_problems(index: dict[str, Any] | None, index_path: Path, main_stamp: dict[str, Any] | None,
                         main_dest: Path, fingerprint: str, dirty: list[str]) -> list[str]:
    """Why the readings study cannot be published beside the published main study (empty: it can)."""
    out = []
    if main_stamp is None:
        out.append(f"{main_dest / 'stamp.json'} not found: publish the main study first (make publish)")
    elif not same_code(main_stamp.get("runs_code_fingerprint"), fingerprint):
        out.append(f"the published main study's runs are of code {main_stamp.get('runs_code_fingerprint')}, the "
                   f"current code is {fingerprint}: its column would not be comparable")
    if not index or not index.get("studies"):
        out.append(f"{index_path} lists no studies: run the sensitivity stage first (sensitivity.n-seeds > 0)")
    for st in (index or {}).get("studies") or []:
        meta_path = Path(st["study"]) / "eval" / "meta.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        if not meta:
            out.append(f"study {st['name']!r}: {meta_path} not found")
            continue
        out += [f"study {st['name']!r}: {p}" for p in problems(Path(st["study"]), meta, fingerprint, [], False)]
    if dirty:
        out.append("uncommitted changes to code or configuration: " + ", ".join(dirty[:10]))
    return out


def merge_studies(committed: list[dict[str, Any]], new: list[dict[str, Any]]
                  ) -> tuple[list[dict[str, Any]], dict[str, tuple[list[bool], frozenset[float]]]]:
    """The studies of a published readings study with those of a later stage run added, and for each study joined
    the parts of the published one it keeps and the strengths the new one supersedes.

    A new study of the same name or table directory as a committed one replaces it when it covers every seed
    and strength of it (a one-reading combination supersedes that reading's smaller study, as in one stage
    run), and is joined with it when it is the same reading at other strengths, or supersedes only some of the
    stage runs it was joined from (:mod:`armrepro.publish.study_join`: the tables are then joined row by row, in the
    committed place); anything else would drop published runs and raises ValueError. The committed order is
    kept, new studies go last."""
    from armrepro.publish.study_join import budget, join_entries, kept_parts

    out: list[dict[str, Any]] = []
    joins: dict[str, tuple[list[bool], frozenset[float]]] = {}
    for st in committed:
        match = [n for n in new if n["name"] == st["name"] or n["study"] == st["study"]]
        if not match:
            out.append(st)
            continue
        for n in match:
            keep = kept_parts(st, n)
            if any(keep):
                joins[n["name"]] = (keep, budget(n.get("overrides"))[1] or frozenset())
                out.append(join_entries(st, n, keep))
    return out + [n for n in new if n["name"] not in joins], joins


def _pass_files(k: int) -> tuple[str, str]:
    """The names of stage run ``k``'s params.yaml and dvc.lock in the published directory (1: the plain names)."""
    return ("params.yaml", "dvc.lock") if k == 1 else (f"params.pass{k}.yaml", f"dvc.pass{k}.lock")


def _regenerate(dest: Path, k: int, profile: str, backend: str) -> str:
    """The commands that regenerate stage run ``k`` and publish it (``--merge`` after the first)."""
    params = _pass_files(k)[0]
    return (f"cp {dest.as_posix()}/{params} params.yaml && dvc repro -s sensitivity && python -m armrepro.publish "
            f"--sensitivity-only{' --merge' if k > 1 else ''} --profile {profile} --backend {backend} "
            "--readme README.md")


def write_readings(out: Path, stamp: dict[str, Any], why_index: dict[str, Any], main_inp: Any, main_dest: Path,
                   main_commit: str, commit: str) -> None:
    """Write the readings study's ``why.md``, ``stamp.json`` and ``STAMP.md`` into ``out`` (its tables there already).

    why.md is computed now, by the code at ``commit``, from the studies of ``why_index`` and, for its
    main-study column, from ``main_inp``: the main study published at ``main_dest`` by the code at
    ``main_commit``. The stamp records both commits (the readings' runs may be older than the main
    study they are shown beside).
    """
    from armrepro.report import why

    stamp = {**stamp, "main_study_commit": main_commit,
             "why_md": {"git_commit": commit, "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                        "main_study_commit": main_commit}}
    passes = stamp.get("passes") or []
    fp, profile, backend = stamp["code_fingerprint"], stamp["profile"], stamp["backend"]
    m = stamp["machine"]
    if len(passes) <= 1:
        runs_text = (f"at commit `{stamp['git_commit'][:12]}` on {m['cpu']} ({m['cores']} cores), "
                     f"{stamp['date'][:10]}. Stage wall time {stamp.get('stage_wall_min')} min, of it training "
                     f"{stamp.get('train_wall_min')} min ({stamp.get('trained_runs')} runs trained)")
    else:
        runs_text = (f"in {len(passes)} stage runs (same code): " + "; ".join(
            f"{', '.join(p['studies'])} at commit `{str(p['git_commit'])[:12]}` on {p['machine']['cpu']} "
            f"({p['machine']['cores']} cores), {str(p['date'])[:10]}, {p.get('trained_runs')} runs trained in "
            f"{p.get('train_wall_min')} min, stage wall {p.get('stage_wall_min')} min" for p in passes))
    head = [f"# Why our numbers differ: the readings measured ({profile} profile, {backend} backend)", "",
            f"Each reading of the paper's open points set against the main study (`{main_dest.as_posix()}/`, the "
            "current default): first what it moves, then what it is, then the detail. Who trained what, where and "
            "when: `STAMP.md`; each study's tables: `<study>/`.", ""]
    body = why.section(main_inp, why_index, out / "figures", out)
    (out / "why.md").write_text("\n".join(head + body[2:]) + "\n")
    (out / "stamp.json").write_text(json.dumps(stamp, indent=2, sort_keys=True))
    names = list(stamp["studies"])
    lines = [f"# Readings study: {profile} profile, {backend} backend", "",
             f"- produced by the code at commit `{stamp['git_commit']}` (code fingerprint `{fp}`)",
             f"- studies: {', '.join(names)}; {stamp['n_runs']} study runs (a run a reading shares with the baseline "
             f"counts in each; {stamp['trained_runs']} trained by "
             f"{'these stage runs' if len(passes) > 1 else 'this stage run'})",
             f"- stage wall {stamp['stage_wall_min']} min (training {stamp['train_wall_min']} min)",
             f"- trained and evaluated by the code of fingerprint `{fp}` (the main study's) {runs_text}",
             f"- why.md computed by the code at commit `{stamp['why_md']['git_commit']}`, "
             f"{stamp['why_md']['date'][:10]}; its main-study column: `{main_dest.as_posix()}/` (commit "
             f"`{main_commit}`)"]
    if len(passes) <= 1:
        lines += provenance_lines(stamp, stamp.get("params_changed") or {}, stamp.get("left_out") or [])
    else:
        lines += [f"- {len(passes)} stage runs of the same code, each published in turn (the later with `--merge`: "
                  "its studies added; a study of the same name or directory replaced when the later one covers its seeds "
                  "and strengths, joined with it row by row at other strengths):"]
        for p in passes:
            joined = (f" (joined row by row with the published {', '.join(p['joined'])} at other strengths)"
                      if p.get("joined") else "")
            lines += [f"  - stage run {p['pass']}: {', '.join(p['studies'])}{joined}; commit `{p['git_commit']}`; "
                      f"{p.get('trained_runs')} runs trained in {p.get('train_wall_min')} min, stage wall "
                      f"{p.get('stage_wall_min')} min"]
            lines += ["    " + x for x in provenance_lines(p, p.get("params_changed", {}), p.get("left_out", []),
                                                          _pass_files(int(p["pass"])))]
    (out / "STAMP.md").write_text("\n".join(lines + [""]))


def publish_sensitivity(a: argparse.Namespace) -> int:
    """Publish the readings study alone into ``<dest>/<profile>/sensitivity/``: its tables, ``why.md`` (the
    report's "Why our numbers differ", whose main-study column is read from the main study's published tables),
    the run records and a stamp; the README block gets a line for it. With ``a.merge`` the studies of this stage
    run are added to those already published there (same code fingerprint required), each stage run (*pass*)
    stamped on its own. Returns the exit status."""
    import pandas as pd

    from armrepro.publish.study_join import join_tables
    from armrepro.report import inputs as I
    from armrepro.report import results as R
    from armrepro.report import tables as T
    from armrepro.report import why
    from armrepro.runs.identity import code_fingerprint, library_versions

    main_dest = Path(a.dest) / a.profile
    dest = main_dest / SENSITIVITY_DIR
    index_path = Path(a.sensitivity_root) / a.profile / a.backend / "index.json"
    index = why.read_index(index_path)
    stamp_path = main_dest / "stamp.json"
    main_stamp = json.loads(stamp_path.read_text()) if stamp_path.is_file() else None
    commit, dirty = git_state(Path.cwd())
    fp = code_fingerprint()["id"]
    why_not = sensitivity_problems(index, index_path, main_stamp, main_dest, fp, [] if a.allow_dirty else dirty)
    why_not += runs_being_written([Path(a.sensitivity_root) / a.profile / a.backend])
    old_index, old_stamp = None, None
    if a.merge:
        old_index, old_stamp = why.read_index(dest / "index.json"), I.read_meta(dest / "stamp.json")
        if old_index is None or old_stamp is None:
            why_not.append(f"{dest} holds no published readings study to merge with: publish without --merge")
        elif not same_code(old_stamp.get("code_fingerprint"), fp):
            why_not.append(f"the published readings study is of code {old_stamp.get('code_fingerprint')}, the current "
                           f"code is {fp}: rerun it (publish without --merge)")
    if why_not:
        print("publish: refused:\n  " + "\n  ".join(why_not), file=sys.stderr)
        return 1
    assert index is not None and main_stamp is not None
    tmp = fresh_tmp(dest)
    left: list[str] = []
    for st in index["studies"]:
        left += copy_tables(Path(st["study"]), tmp / st["name"], int(a.max_table_mb * 2**20))
    passes: list[dict[str, Any]] = []
    studies, joins = list(index["studies"]), {}
    if old_index is not None and old_stamp is not None:
        passes = old_stamp.get("passes") or [_pass_record(old_stamp, 1)]
        try:
            studies, joins = merge_studies(old_index["studies"], index["studies"])
        except ValueError as exc:
            print(f"publish: refused: {exc}", file=sys.stderr)
            shutil.rmtree(tmp, ignore_errors=True)
            return 1
        new_names = {st["name"] for st in index["studies"]}
        for st in studies:
            if st["name"] not in new_names:
                shutil.copytree(dest / st["name"], tmp / st["name"])
            elif st["name"] in joins:
                # the same reading at other strengths: the published tables and this stage run's, row by row
                keep, drop = joins[st["name"]]
                left += join_tables(dest / st["name"], tmp / st["name"], tmp / st["name"], st["overrides"], keep,
                                    drop, GZIP_ABOVE, int(a.max_table_mb * 2**20))
        for p in passes:
            for f in _pass_files(int(p["pass"])):
                if (dest / f).is_file():
                    shutil.copy2(dest / f, tmp / f)
    k = len(passes) + 1
    for f, name in zip(RUN_RECORDS, _pass_files(k)):
        if Path(f).is_file():
            shutil.copy2(f, tmp / name)
    this = {"pass": k, "git_commit": (commit or "?") + ("-dirty" if dirty else ""), "machine": machine(),
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "studies": [str(st["name"]) for st in index["studies"]],
            **({"joined": list(joins)} if joins else {}), "trained_runs": index.get("trained_runs"),
            "train_wall_min": index.get("train_wall_min"), "stage_wall_min": index.get("stage_wall_min"),
            "params_changed": params_changes(Path.cwd(), Path("params.yaml")) if Path("params.yaml").is_file() else {},
            "left_out": left, "regenerate": _regenerate(dest, k, a.profile, a.backend)}
    passes.append(this)
    # the first stage run's request (n_seeds, strengths, more) stays; why.md reads each study's budget from its overrides
    kept = ("n_seeds", "strengths", "more") if old_index is not None else ()
    merged = {**(old_index or {}), **{key: v for key, v in index.items() if key not in kept}, "studies": studies}
    if len(passes) > 1:
        merged.update({"passes": len(passes), "trained_runs": sum(int(p.get("trained_runs") or 0) for p in passes),
                       "train_wall_min": round(sum(float(p.get("train_wall_min") or 0) for p in passes), 1),
                       "stage_wall_min": round(sum(float(p.get("stage_wall_min") or 0) for p in passes), 1)})
    merged.pop(why.INDEX_DIR_KEY, None)  # where this process read it from: not part of the record
    (tmp / "index.json").write_text(json.dumps(merged, indent=2))
    main_inp = I.load(main_dest)
    names = [str(st["name"]) for st in studies]
    stamp = {"git_commit": this["git_commit"], "profile": a.profile, "backend": a.backend, "studies": names,
             "code_fingerprint": fp, "n_runs": int(sum(int(st.get("n_runs", 0)) for st in studies)),
             "trained_runs": merged.get("trained_runs"), "train_wall_min": merged.get("train_wall_min"),
             "stage_wall_min": merged.get("stage_wall_min"),
             "machine": this["machine"], "date": this["date"], "versions": library_versions(),
             "left_out": [x for p in passes for x in p.get("left_out", [])],
             "params_changed": this["params_changed"],
             "regenerate": " && ".join(str(p["regenerate"]) for p in passes)}
    if len(passes) > 1:
        stamp["passes"] = passes
    local = {**merged, "studies": [{**st, "study": str(tmp / st["name"])} for st in studies]}
    write_readings(tmp, stamp, local if a.merge else index, main_inp, main_dest, str(main_stamp.get("git_commit")),
                   this["git_commit"])
    swap_in(tmp, dest)
    if a.readme:
        readme = Path(a.readme)
        runs = I.normalize(pd.read_csv(main_dest / "eval" / "runs.csv"))
        block = readme_block(a.profile, main_dest.as_posix(), main_stamp, T.table_i_grid(R.table_i(runs)), stamp,
                             findings_lines(main_inp))
        readme.write_text(replace_block(readme.read_text(), block))
    print(f"publish: readings study ({', '.join(names)}) -> {dest} (commit {stamp['git_commit'][:12]}"
          f"{f', {len(passes)} stage runs' if len(passes) > 1 else ''})")
    return 0


def commit_fingerprint(repo: Path, commit: str) -> tuple[str | None, str]:
    """(code fingerprint of the source at ``commit`` with this environment's libraries, the full commit id).

    The source is read from git (``git archive``), not from the working tree; (None, reason) when the commit
    cannot be read.
    """
    import tarfile
    import tempfile

    from armrepro.runs.identity import numeric_versions, sources_digest

    full = subprocess.run(["git", "-C", str(repo), "rev-parse", "--verify", f"{commit}^{{commit}}"],
                          capture_output=True, text=True, timeout=10, check=False)
    if full.returncode != 0:
        return None, f"{commit!r} is not a commit of {repo}"
    sha = full.stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        tar = Path(tmp) / "src.tar"
        done = subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", "-o", str(tar), sha, "src/armrepro"],
                              capture_output=True, text=True, timeout=60, check=False)
        if done.returncode != 0:
            return None, f"git archive {sha[:12]} failed: {done.stderr.strip()}"
        with tarfile.open(tar) as tf:
            tf.extractall(Path(tmp) / "tree", filter="data")
        sources = sources_digest(Path(tmp) / "tree" / "src" / "armrepro")
    ident = hashlib.sha256(json.dumps({"sources": sources, "libraries": numeric_versions()}, sort_keys=True).encode())
    return ident.hexdigest()[:16], sha


def _section(text: str, heading: str) -> str | None:
    """The markdown section of ``text`` that starts with ``heading`` (up to the next '## '), or None."""
    start = text.find(heading)
    if start < 0:
        return None
    end = text.find("\n## ", start + len(heading))
    return text[start:] if end < 0 else text[start:end + 1]


FIG5_HEADING = "## Fig 5"
FIG5_FILE = "fig5_example_reaches.png"


def rerender(a: argparse.Namespace) -> int:
    """``--rerender``: the published report and why.md computed again from the committed tables, provenance checked.

    Refuses when the working tree has uncommitted code changes (the report code must be a commit's), when the
    results carry no stamp, or when the runs' code fingerprint differs from that recomputed from the source of
    ``--code-commit``. Fig 5 needs the example reaches' MCAP logs, which are not committed: its figure and section
    are kept from the previous rendering, and say so. Returns the exit status.
    """
    from armrepro.report import inputs as I
    from armrepro.report import results as R
    from armrepro.report import tables as T
    from armrepro.report import why
    from armrepro.report.document import write_report

    repo = Path.cwd()
    dest = Path(a.dest) / a.profile
    stamp = I.read_meta(dest / "stamp.json")
    commit, dirty = git_state(repo)
    why_not = []
    if stamp is None:
        why_not.append(f"{dest / 'stamp.json'} not found: publish the study first")
    if dirty and not a.allow_dirty:
        why_not.append("uncommitted changes to code or configuration: " + ", ".join(dirty[:10]))
    fp, sha = commit_fingerprint(repo, a.code_commit)
    runs_fp = (stamp or {}).get("runs_code_fingerprint")
    if fp is None:
        why_not.append(sha)
    elif stamp is not None and not same_code(fp, runs_fp):
        why_not.append(f"the runs' code fingerprint {runs_fp} is not that of commit {sha[:12]} ({fp}): name the clean "
                       "commit whose code trained them with --code-commit")
    if bool(a.stage_from) != bool(a.stage):
        why_not.append("--stage-from and --stage go together: the study to take tables from and which stages")
    taken: dict[str, Any] = {}
    for st in a.stage if a.stage_from else []:
        meta = I.read_meta(Path(a.stage_from) / st / "meta.json")
        if meta is None:
            why_not.append(f"{Path(a.stage_from) / st / 'meta.json'} not found: run the {st} stage first")
            continue
        fps = {meta.get("code_fingerprint")} | set(meta.get("code_fingerprints") or [])
        fps.discard(None)
        if fps and not all(same_code(f, runs_fp) for f in fps):
            why_not.append(f"the {st} stage's runs are of code {sorted(fps)}, the published runs of {runs_fp}")
        taken[st] = {"from": Path(a.stage_from).as_posix(), "git_commit": meta.get("git_commit"),
                     "runs": meta.get("evaluated_runs"), "fingerprints": sorted(fps)}
    if why_not:
        print("publish: refused:\n  " + "\n  ".join(why_not), file=sys.stderr)
        return 1
    assert stamp is not None
    tmp = fresh_tmp(dest)
    shutil.rmtree(tmp)
    shutil.copytree(dest, tmp)
    for st in taken:
        shutil.rmtree(tmp / st, ignore_errors=True)
        left = copy_tables(Path(a.stage_from), tmp, int(a.max_table_mb * 2**20), only=(st,))
        if left:
            print(f"publish: left out of {st} (too large): {', '.join(left)}", file=sys.stderr)
    recorded = stamp.get("runs_git_commit") or (I.read_meta(dest / "eval" / "meta.json") or {}).get("git_commit") or "?"
    how = f"code fingerprint `{fp}` recomputed from commit {sha[:12]}'s source and the installed libraries"
    provenance = {"commit": sha, "recorded_commit": recorded, "fingerprint": fp, "how": how}
    inp = I.load(tmp)
    inp.provenance = provenance
    inp.sensitivity_index = why.read_index(tmp / SENSITIVITY_DIR / "index.json")
    old_report = (dest / "report.md").read_text() if (dest / "report.md").is_file() else ""
    old_fig5 = dest / "figures" / FIG5_FILE
    write_report(inp, tmp / "report.md", tmp / "figures")
    text = (tmp / "report.md").read_text()
    kept, new = _section(old_report, FIG5_HEADING), _section(text, FIG5_HEADING)
    if kept and new and old_fig5.is_file():
        shutil.copy2(old_fig5, tmp / "figures" / FIG5_FILE)
        note = (f"\n{KEPT_NOTE_START} kept from the rendering of {str(stamp.get('date', '?'))[:10]}: they are "
                "drawn from the example reaches' MCAP logs, which are not committed._\n\n")
        head, _, rest = kept.partition("\n\n")
        while rest.startswith(KEPT_NOTE_START):  # the notes of earlier re-renderings: one note, the latest
            rest = rest.partition("\n\n")[2]
        text = text.replace(new, head + "\n\n" + note.lstrip("\n") + rest)
        (tmp / "report.md").write_text(text)
    now = datetime.now(timezone.utc).isoformat(timespec="seconds")
    stamp = {**stamp, "git_commit": sha, "runs_git_commit": recorded, "code_commit_matched": how,
             "rendered": {"git_commit": commit, "date": now},
             "stages_added": {**(stamp.get("stages_added") or {}), **{k: {**v, "date": now} for k, v in taken.items()}}}
    (tmp / "stamp.json").write_text(json.dumps(stamp, indent=2, sort_keys=True))
    sens = stamp.get("sensitivity_studies") or []
    (tmp / "STAMP.md").write_text("\n".join([
        f"# Results: {a.profile} profile, {stamp['backend']} backend", "",
        f"- code: commit `{sha}` (clean). The runs recorded `{recorded}` when they were trained; their code "
        f"fingerprint `{runs_fp}` equals the {how}",
        f"- report.md rendered again from these tables by the code at commit `{commit}` on {now[:10]} "
        "(`python -m armrepro.publish --rerender`)",
        *[f"- `{k}/` added on {str(v.get('date'))[:10]}: evaluated from `{v.get('from')}` by the code at commit "
          f"`{v.get('git_commit')}` ({v.get('runs')} runs of code {', '.join(v.get('fingerprints') or ['?'])})"
          for k, v in (stamp.get("stages_added") or {}).items()],
        f"- {stamp['n_runs']} runs; sensitivity studies: {', '.join(sens) or 'published separately (sensitivity/)'}; "
        f"extra-training controllers: {stamp.get('extra_training_runs')}",
        *provenance_lines(stamp, stamp.get("params_changed") or {}, stamp.get("left_out") or []), ""]))
    sdir = tmp / SENSITIVITY_DIR
    sens_stamp = I.read_meta(sdir / "stamp.json")
    if sens_stamp is not None and inp.sensitivity_index:
        local = {**inp.sensitivity_index,
                 "studies": [{**st, "study": str(sdir / st["name"])} for st in inp.sensitivity_index["studies"]]}
        write_readings(sdir, sens_stamp, local, inp, dest, sha, str(commit))
    swap_in(tmp, dest)
    if a.readme:
        readme = Path(a.readme)
        block = readme_block(a.profile, dest.as_posix(), stamp, T.table_i_grid(R.table_i(inp.eval_runs)), sens_stamp,
                             findings_lines(inp))
        readme.write_text(replace_block(readme.read_text(), block))
    print(f"publish: {dest} rendered again (code commit {sha[:12]}, report code {str(commit)[:12]})")
    return 0


def findings_lines(inp: Any) -> list[str]:
    """The README's verdict lines: the report's "What this reproduction finds", grouped by verdict.

    ``inp``: the study's report inputs, or the directory to load them from; [] when its tables cannot be read
    (a study published without the report's tables has no verdicts to show).
    """
    from armrepro.report import findings
    from armrepro.report import inputs as I

    try:
        loaded = I.load(inp) if isinstance(inp, (str, Path)) else inp
        return findings.brief(findings.compute(loaded))
    except (I.MissingInputError, KeyError, ValueError):
        return []


def _pass_record(stamp: dict[str, Any], k: int) -> dict[str, Any]:
    """Stage run ``k`` as recorded by the stamp of a readings study published from that run alone."""
    keys = ("git_commit", "machine", "date", "studies", "trained_runs", "train_wall_min", "stage_wall_min",
            "params_changed", "left_out", "regenerate")
    return {"pass": k, **{key: stamp.get(key) for key in keys}}


if __name__ == "__main__":
    sys.exit(main())
