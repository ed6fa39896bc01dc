"""Publishing a study's results (armrepro.publish): what is copied, what is refused, the stamp, the README block."""

from __future__ import annotations

import json
import random
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from armrepro.publish import publish
from armrepro.runs.identity import code_fingerprint


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True)


@pytest.fixture()
def study(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A git repo with a finished (fake) paper study under outputs/paper/batched, committed code."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "code.py").write_text("x = 1\n")
    (tmp_path / "README.md").write_text(f"# x\n\nintro\n\n{publish.BEGIN}\nold\n{publish.END}\n\n## More\n")
    (tmp_path / "params.yaml").write_text("profile: quick\nsensitivity:\n  n-seeds: 0\n  strengths: [1.0]\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "-c", "user.email=a@b", "-c", "user.name=a", "add", "-A")
    _git(tmp_path, "-c", "user.email=a@b", "-c", "user.name=a", "commit", "-qm", "code")
    # as `dvc exp run -S profile=paper -S sensitivity.n-seeds=8` leaves it
    (tmp_path / "params.yaml").write_text("profile: paper\nsensitivity:\n  n-seeds: 8\n  strengths: [1.0]\n")
    s = tmp_path / "outputs" / "paper" / "batched"
    (s / "eval" / "logs").mkdir(parents=True)
    (s / "figures").mkdir()
    (s / "report.md").write_text("# report\n![f](figures/a.png)\n")
    (s / "figures" / "a.png").write_bytes(b"\x89PNG")
    rows = [{"algo": a, "her": h, "strength": st, "seed": i, "condition": ("DDPG" if a == "ddpg" else "TD3")
             + ("-HER" if h else ""), "trained": i % 2 == 0, "fraction_success": 0.5}
            for a in ("ddpg", "td3") for h in (False, True) for st in (0.5, 1.0) for i in range(4)]
    pd.DataFrame(rows).to_csv(s / "eval" / "runs.csv", index=False)
    # > 0.5 MB even gzipped (random hex): left out below
    (s / "eval" / "reaches.csv").write_text("a\n" + random.Random(0).randbytes(600_000).hex() + "\n")
    (s / "eval" / "logs" / "r.mcap").write_bytes(b"\x89MCAP0\r\n")
    (s / "eval" / "meta.json").write_text(json.dumps({"partial": False, "missing_runs": [], "stale_runs": [],
                                                      "n_bad_inputs": 0,
                                                      "code_fingerprint": code_fingerprint()["id"]}))
    return s


def test_publish_copies_small_tables_and_figures_stamps_and_fills_the_readme(study: Path, tmp_path: Path) -> None:
    assert publish.main(["--readme", "README.md", "--max-table-mb", "0.5"]) == 0
    out = tmp_path / "results" / "paper"
    assert (out / "report.md").read_text() == (study / "report.md").read_text()
    assert (out / "figures" / "a.png").is_file() and (out / "eval" / "runs.csv").is_file()
    assert not (out / "eval" / "reaches.csv").exists() and not list(out.rglob("*.mcap"))
    stamp = json.loads((out / "stamp.json").read_text())
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=tmp_path).stdout.strip()
    assert stamp["git_commit"] == head and stamp["profile"] == "paper" and stamp["backend"] == "batched"
    assert stamp["n_runs"] == 32 and stamp["machine"]["cores"] and "eval/reaches.csv" in stamp["left_out"][0]
    assert head[:12] in (out / "STAMP.md").read_text()
    # the parameters as run are kept beside the results, and what differs from the committed ones is stamped
    assert (out / "params.yaml").read_text() == (tmp_path / "params.yaml").read_text()
    assert stamp["params_changed"] == {"profile": ["quick", "paper"], "sensitivity.n-seeds": [0, 8]}
    assert "`sensitivity.n-seeds` 0 → 8" in (out / "STAMP.md").read_text()
    assert stamp["regenerate"].startswith("cp results/paper/params.yaml params.yaml && dvc repro")
    readme = (tmp_path / "README.md").read_text()
    assert "old" not in readme and readme.endswith("## More\n") and "results/paper/report.md" in readme
    assert "0.50 (paper 0.34)" in readme  # Table I grid: 2 of 4 DDPG at 100 % trained, beside the paper's
    # what the published study does not hold yet is said in the block
    assert "readings studies: none yet; extra training (§IV.A): not yet run." in readme
    assert stamp["extra_training_runs"] == 0 and "extra-training controllers: 0" in (out / "STAMP.md").read_text()


def test_large_tables_are_committed_gzipped_and_read_back_by_the_report(tmp_path: Path) -> None:
    from armrepro.publish import tables
    from armrepro.report import inputs

    src = tmp_path / "study"
    (src / "eval").mkdir(parents=True)
    reaches = pd.DataFrame([{**{c: 0 for c in tables.EVAL_REACH_COLUMNS}, "algo": "td3", "her": i % 2 == 0,
                             "strength": 1.0, "seed": i % 32, "condition": "TD3", "reach": i} for i in range(20_000)])
    reaches.to_csv(src / "eval" / "reaches.csv", index=False)
    (src / "eval" / "runs.csv").write_text("algo,seed\ntd3,0\n")  # small: copied as it is
    assert (src / "eval" / "reaches.csv").stat().st_size > publish.GZIP_ABOVE
    assert publish.copy_tables(src, tmp_path / "a", 2**20) == []
    packed = tmp_path / "a" / "eval" / "reaches.csv.gz"
    assert packed.is_file() and not (tmp_path / "a" / "eval" / "reaches.csv").exists()
    assert (tmp_path / "a" / "eval" / "runs.csv").read_text() == "algo,seed\ntd3,0\n"
    publish.copy_tables(src, tmp_path / "b", 2**20)  # identical content, identical bytes: no churn in git
    assert (tmp_path / "b" / "eval" / "reaches.csv.gz").read_bytes() == packed.read_bytes()
    back = inputs.read_table(tmp_path / "a" / "eval" / "reaches.csv", tables.EVAL_REACH_COLUMNS, "evaluate")
    assert len(back) == 20_000 and list(back["reach"][:3]) == [0, 1, 2] and back["her"].dtype == bool
    packed.write_bytes(packed.read_bytes()[:100])  # truncated: a clear error, not a traceback from gzip
    with pytest.raises(inputs.MissingInputError, match="unreadable"):
        inputs.read_table(tmp_path / "a" / "eval" / "reaches.csv", tables.EVAL_REACH_COLUMNS, "evaluate")
    assert publish.copy_tables(src, tmp_path / "c", 1000)[0].startswith("eval/reaches.csv (")  # too big even gzipped


def test_publish_names_the_extra_training_it_holds(study: Path, tmp_path: Path) -> None:
    (study / "extra_training").mkdir()
    (study / "extra_training" / "meta.json").write_text(json.dumps({"n_runs": 5, "max_per_class": 3}))
    assert publish.main(["--readme", "README.md"]) == 0
    assert "extra training (§IV.A): 5 controllers." in (tmp_path / "README.md").read_text()


def test_publish_refuses_partial_stale_or_uncommitted(study: Path, tmp_path: Path, capsys) -> None:
    meta = json.loads((study / "eval" / "meta.json").read_text())
    (study / "eval" / "meta.json").write_text(json.dumps({**meta, "partial": True, "missing_runs": ["x"]}))
    assert publish.main([]) == 1
    assert "partial (1 runs missing)" in capsys.readouterr().err
    (study / "eval" / "meta.json").write_text(json.dumps({**meta, "code_fingerprint": "other"}))
    assert publish.main([]) == 1
    assert "evaluated with code other" in capsys.readouterr().err
    (study / "eval" / "meta.json").write_text(json.dumps(meta))
    (tmp_path / "src" / "code.py").write_text("x = 2\n")
    assert publish.main([]) == 1
    assert "uncommitted changes to code or configuration: src/code.py" in capsys.readouterr().err
    assert not (tmp_path / "results").exists()
    (tmp_path / "params.yaml").write_text("profile: quick\n")
    assert publish.main(["--allow-dirty"]) == 1
    assert "params.yaml says profile 'quick', not 'paper'" in capsys.readouterr().err
    (tmp_path / "params.yaml").write_text("profile: paper\n")
    assert publish.main(["--allow-dirty"]) == 0
    assert json.loads((tmp_path / "results" / "paper" / "stamp.json").read_text())["git_commit"].endswith("-dirty")


def _sensitivity(tmp_path: Path, fingerprint: str, partial: bool = False, strength: float | None = None) -> Path:
    """A finished (fake) readings study under outputs/sensitivity/paper/batched: index.json and two studies
    (of 8 seeds at ``strength`` when given: overrides and a strength column, as the stage writes them)."""
    root = tmp_path / "outputs" / "sensitivity" / "paper" / "batched"
    entries = []
    for name, sub in (("baseline", ""), ("joint-damping", "reading=joint-damping")):
        st = root / sub if sub else root
        (st / "eval").mkdir(parents=True, exist_ok=True)
        (st / "eval" / "runs.csv").write_text("algo,seed\nddpg,0\n" if strength is None
                                              else f"algo,strength,seed\nddpg,{strength},0\n")
        (st / "eval" / "meta.json").write_text(json.dumps({"partial": partial, "missing_runs": ["x"] if partial else [],
                                                          "stale_runs": [], "code_fingerprint": fingerprint,
                                                          "expected_runs": 32}))
        entries.append({"name": name, "study": st.relative_to(tmp_path).as_posix(), "n_runs": 32})
        if strength is not None:
            entries[-1]["overrides"] = ["seed=range(0,8)", f"strength={strength}",
                                        *([f"reading=[{name}]"] if sub else [])]
    (root / "index.json").write_text(json.dumps({"profile": "paper", "backend": "batched", "n_seeds": 8,
                                                 "strengths": [1.0], "studies": entries, "trained_runs": 64,
                                                 "train_wall_min": 90.0, "stage_wall_min": 100.0}))
    return root


@pytest.fixture()
def fake_section(monkeypatch: pytest.MonkeyPatch) -> list:
    """why.section and the table loader replaced: the section's content is tested in test_report; here only
    what publish does with it. Records the main-study directory the section was given."""
    from armrepro.report import inputs, why

    seen: list = []
    monkeypatch.setattr(inputs, "load", lambda path: seen.append(Path(path)) or "main-inputs")
    monkeypatch.setattr(publish, "findings_lines", lambda inp: ["- **holds**: (the findings of the main study)."])
    monkeypatch.setattr(why, "section", lambda main, index, *args, **kwargs: ["## Why", "", f"rows of {len(index['studies'])} studies",
                                                             f"main: {main}"])
    return seen


def test_publish_sensitivity_only_beside_the_published_main_study(study: Path, tmp_path: Path,
                                                                  fake_section: list) -> None:
    assert publish.main(["--readme", "README.md"]) == 0  # the main study first
    main_report = (tmp_path / "results" / "paper" / "report.md").read_text()
    _sensitivity(tmp_path, code_fingerprint()["id"])
    assert publish.main(["--sensitivity-only", "--readme", "README.md"]) == 0
    out = tmp_path / "results" / "paper" / "sensitivity"
    assert (out / "index.json").is_file() and (out / "baseline" / "eval" / "runs.csv").is_file()
    assert (out / "joint-damping" / "eval" / "runs.csv").is_file() and (out / "params.yaml").is_file()
    assert fake_section == [tmp_path / "results" / "paper"] or fake_section == [Path("results/paper")]
    text = (out / "why.md").read_text()
    assert text.startswith("# Why our numbers differ") and "rows of 2 studies" in text and "main: main-inputs" in text
    stamp = json.loads((out / "stamp.json").read_text())
    assert stamp["studies"] == ["baseline", "joint-damping"] and stamp["n_runs"] == 64
    assert stamp["code_fingerprint"] == code_fingerprint()["id"] and stamp["train_wall_min"] == 90.0
    assert stamp["regenerate"].endswith("--sensitivity-only --profile paper --backend batched --readme README.md")
    # the main study's results are untouched, and the README block gets a line for the readings study
    assert (tmp_path / "results" / "paper" / "report.md").read_text() == main_report
    readme = (tmp_path / "README.md").read_text()
    assert "readings studies: published separately, below" in readme
    assert "[why our numbers differ](results/paper/sensitivity/why.md)" in readme and "baseline, joint-damping" in readme
    # a later publish of the main study (same code) whose outputs hold no readings study keeps the published one,
    # and computes its why.md again against the new main study (here: of a later commit)
    (tmp_path / "outputs" / "sensitivity" / "paper" / "batched" / "index.json").unlink()
    first_main = json.loads((tmp_path / "results" / "paper" / "stamp.json").read_text())["git_commit"]
    assert stamp["main_study_commit"] == first_main == stamp["why_md"]["main_study_commit"]
    (tmp_path / "notes.txt").write_text("a later commit")
    _git(tmp_path, "add", "-A")
    _git(tmp_path, "-c", "user.email=a@b", "-c", "user.name=a", "commit", "-qm", "later")
    later = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=tmp_path).stdout.strip()
    fake_section.clear()
    assert publish.main(["--readme", "README.md"]) == 0
    assert fake_section == [Path("results/paper.tmp")]  # the new main study, before its swap-in
    again = (out / "why.md").read_text()
    assert again == text  # the same tables give the same why.md; which main study it was set against: STAMP.md
    kept = json.loads((out / "stamp.json").read_text())
    assert kept["main_study_commit"] == later == kept["why_md"]["git_commit"]
    assert {k: v for k, v in kept.items() if k not in ("main_study_commit", "why_md")} == {
        k: v for k, v in stamp.items() if k not in ("main_study_commit", "why_md")}  # the readings' own stamp kept
    assert f"its main-study column: `results/paper/` (commit `{later}`)" in (out / "STAMP.md").read_text()
    assert (out / "joint-damping" / "eval" / "runs.csv").is_file()
    assert "sensitivity/why.md" in (tmp_path / "README.md").read_text()


def test_publish_sensitivity_only_refuses_without_comparable_main_study_or_with_unfinished_studies(
        study: Path, tmp_path: Path, fake_section: list, capsys) -> None:
    fp = code_fingerprint()["id"]
    _sensitivity(tmp_path, fp)
    assert publish.main(["--sensitivity-only"]) == 1
    assert "publish the main study first" in capsys.readouterr().err
    assert publish.main([]) == 0
    stamp_path = tmp_path / "results" / "paper" / "stamp.json"
    stamp = json.loads(stamp_path.read_text())
    stamp_path.write_text(json.dumps({**stamp, "runs_code_fingerprint": "other"}))
    assert publish.main(["--sensitivity-only"]) == 1
    assert "main study's runs are of code other" in capsys.readouterr().err
    stamp_path.write_text(json.dumps(stamp))
    _sensitivity(tmp_path, fp, partial=True)
    assert publish.main(["--sensitivity-only"]) == 1
    assert "study 'joint-damping': the study is partial (1 runs missing)" in capsys.readouterr().err
    _sensitivity(tmp_path, "older")
    assert publish.main(["--sensitivity-only"]) == 1
    assert "study 'baseline': the runs were evaluated with code older" in capsys.readouterr().err
    assert not (tmp_path / "results" / "paper" / "sensitivity" / "why.md").exists() and fake_section == []


def test_publish_merge_adds_a_later_stage_run_to_the_published_readings_study(
        study: Path, tmp_path: Path, fake_section: list, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    from armrepro.report import why

    fp = code_fingerprint()["id"]
    assert publish.main([]) == 0
    root = _sensitivity(tmp_path, fp)
    assert publish.main(["--sensitivity-only", "--merge"]) == 1  # nothing published yet to merge with
    assert "no published readings study to merge with" in capsys.readouterr().err
    assert publish.main(["--sensitivity-only"]) == 0  # stage run 1: baseline, joint-damping
    out = tmp_path / "results" / "paper" / "sensitivity"
    first_params = (out / "params.yaml").read_text()
    # stage run 2 (the stage's own table directory is emptied by DVC first): the combination alone, whose
    # directory is joint-damping's (a one-reading combination), so it supersedes that study
    (root / "eval" / "runs.csv").unlink()
    (root / "reading=joint-damping" / "eval" / "runs.csv").write_text("algo,seed\nddpg,0\nddpg,1\n")
    (root / "index.json").write_text(json.dumps({
        "profile": "paper", "backend": "batched", "n_seeds": 0, "strengths": [1.0], "trained_runs": 256,
        "train_wall_min": 80.0, "stage_wall_min": 95.0,
        "studies": [{"name": "combination joint-damping", "combination": True, "n_runs": 256,
                     "study": "outputs/sensitivity/paper/batched/reading=joint-damping"}]}))
    (tmp_path / "params.yaml").write_text("profile: paper\nsensitivity:\n  n-seeds: 0\n  combination: [joint-damping]\n")
    seen: list = []
    monkeypatch.setattr(why, "section", lambda main, index, *a, **k: seen.append(index) or ["## Why", "", "merged"])
    assert publish.main(["--sensitivity-only", "--merge", "--readme", "README.md"]) == 0
    index = json.loads((out / "index.json").read_text())
    assert [s["name"] for s in index["studies"]] == ["baseline", "combination joint-damping"]
    assert index["n_seeds"] == 8 and index["passes"] == 2 and index["trained_runs"] == 320
    # the section reads every study from the published copies: the kept one from stage run 1's
    assert [Path(s["study"]).name for s in seen[0]["studies"]] == ["baseline", "combination joint-damping"]
    assert (out / "baseline" / "eval" / "runs.csv").read_text() == "algo,seed\nddpg,0\n"
    assert (out / "combination joint-damping" / "eval" / "runs.csv").read_text().count("ddpg") == 2
    assert not (out / "joint-damping").exists()
    assert (out / "params.yaml").read_text() == first_params
    assert "combination: [joint-damping]" in (out / "params.pass2.yaml").read_text()
    stamp = json.loads((out / "stamp.json").read_text())
    assert [p["pass"] for p in stamp["passes"]] == [1, 2] and stamp["n_runs"] == 288
    assert stamp["passes"][0]["studies"] == ["baseline", "joint-damping"]
    first, second = stamp["regenerate"].split(" && cp ")
    assert "--merge" not in first and "params.pass2.yaml params.yaml" in second and "--sensitivity-only --merge" in second
    text = (out / "STAMP.md").read_text()
    assert "stage run 1: baseline, joint-damping" in text and "`params.pass2.yaml` here" in text
    assert "in 2 stage runs" in (out / "STAMP.md").read_text()  # why.md opens with its findings, not provenance
    readme = (tmp_path / "README.md").read_text()  # the README names each stage run
    assert "baseline, joint-damping: code at commit" in readme and "; combination joint-damping: code at commit" in readme
    # a published study of other code is not merged with
    stamp_path = out / "stamp.json"
    stamp_path.write_text(json.dumps({**stamp, "code_fingerprint": "older"}))
    assert publish.main(["--sensitivity-only", "--merge"]) == 1
    assert "the published readings study is of code older" in capsys.readouterr().err


def test_publish_merge_joins_a_later_stage_run_at_other_strengths(
        study: Path, tmp_path: Path, fake_section: list, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """A stage run of the same readings and seeds at 50 % force, merged into the published 100 % study: each
    study then holds both stage runs' rows (none dropped), in its published place, and the stamp says so."""
    from armrepro.report import why

    fp = code_fingerprint()["id"]
    assert publish.main([]) == 0
    root = _sensitivity(tmp_path, fp, strength=1.0)
    assert publish.main(["--sensitivity-only"]) == 0
    out = tmp_path / "results" / "paper" / "sensitivity"
    _sensitivity(tmp_path, fp, strength=0.5)
    (root / "index.json").write_text(json.dumps({**json.loads((root / "index.json").read_text()), "strengths": [0.5],
                                                 "trained_runs": 64}))
    seen: list = []
    monkeypatch.setattr(why, "section", lambda main, index, *a, **k: seen.append(index) or ["## Why", "", "joined"])
    assert publish.main(["--sensitivity-only", "--merge"]) == 0
    index = json.loads((out / "index.json").read_text())
    assert [s["name"] for s in index["studies"]] == ["baseline", "joint-damping"]
    assert index["studies"][1]["overrides"] == ["seed=range(0,8)", "strength=0.5,1.0", "reading=[joint-damping]"]
    assert index["studies"][1]["n_runs"] == 64 and index["strengths"] == [1.0]  # the first run's request kept
    for name in ("baseline", "joint-damping"):
        runs = pd.read_csv(out / name / "eval" / "runs.csv")
        assert runs["strength"].tolist() == [1.0, 0.5]
        assert json.loads((out / name / "eval" / "meta.json").read_text())["expected_runs"] == 64
    stamp = json.loads((out / "stamp.json").read_text())
    assert stamp["passes"][1]["joined"] == ["baseline", "joint-damping"] and stamp["n_runs"] == 128
    assert "(joined row by row with the published baseline, joint-damping at other strengths)" in (
        out / "STAMP.md").read_text()
    # a stage run that would drop published runs (fewer seeds at a published strength) is refused, nothing written
    before = (out / "index.json").read_text()
    _sensitivity(tmp_path, fp, strength=1.0)
    entries = json.loads((root / "index.json").read_text())
    entries["studies"][1]["overrides"][0] = "seed=range(0,4)"
    (root / "index.json").write_text(json.dumps(entries))
    assert publish.main(["--sensitivity-only", "--merge"]) == 1
    assert "drop published runs" in capsys.readouterr().err
    assert (out / "index.json").read_text() == before and not (out.parent / "sensitivity.tmp").exists()


# --- --rerender: the published report computed again from its committed tables ---------------------------------
@pytest.fixture()
def published(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A git repo with committed code and a published (synthetic) paper study whose runs recorded a dirty tree."""
    from helpers import build, make_outputs

    monkeypatch.chdir(tmp_path)
    (tmp_path / "src" / "armrepro" / "arm").mkdir(parents=True)
    (tmp_path / "src" / "armrepro" / "arm" / "model.py").write_text("K = 1\n")
    (tmp_path / "README.md").write_text(f"# x\n\n{publish.BEGIN}\nold\n{publish.END}\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "-c", "user.email=a@b", "-c", "user.name=a", "add", "-A")
    _git(tmp_path, "-c", "user.email=a@b", "-c", "user.name=a", "commit", "-qm", "code")
    study = make_outputs(tmp_path / "outputs" / "paper" / "batched")
    build(study)
    dest = tmp_path / "results" / "paper"
    dest.parent.mkdir()
    import shutil

    shutil.copytree(study, dest)
    shutil.rmtree(dest / "eval" / "logs")  # MCAP logs are never committed
    fp, _ = publish.commit_fingerprint(tmp_path, "HEAD")
    (dest / "stamp.json").write_text(json.dumps({
        "git_commit": "1234567-dirty", "profile": "paper", "backend": "batched", "n_runs": 40,
        "code_fingerprint": fp, "runs_code_fingerprint": fp, "machine": publish.machine(), "date": "2026-12-24",
        "sensitivity_studies": [], "left_out": [], "params_changed": {}, "extra_training_runs": 0,
        "regenerate": "dvc repro"}))
    return dest


def test_rerender_names_the_clean_commit_whose_code_gives_the_runs_fingerprint(published: Path,
                                                                              tmp_path: Path) -> None:
    assert publish.main(["--rerender", "--readme", "README.md"]) == 0
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=tmp_path).stdout.strip()
    stamp = json.loads((published / "stamp.json").read_text())
    assert stamp["git_commit"] == head and stamp["runs_git_commit"] == "abc1234"
    text = (published / "report.md").read_text()
    assert text.splitlines()[2] == "## What this reproduction finds"
    assert f"`{head}` (code fingerprint" in text and "-dirty" not in (published / "STAMP.md").read_text()
    assert "kept from the rendering of 2026-12-24" in text  # Fig 5 needs the MCAP logs, which are not committed
    assert publish.main(["--rerender", "--readme", "README.md"]) == 0  # rendered again: still one note on Fig 5
    assert (published / "report.md").read_text().count(publish.KEPT_NOTE_START) == 1
    readme = (tmp_path / "README.md").read_text()
    assert "**What the paper profile finds**" in readme and "- **" in readme


def test_rerender_refuses_a_fingerprint_that_no_clean_commit_gives(published: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    stamp = json.loads((published / "stamp.json").read_text())
    (published / "stamp.json").write_text(json.dumps({**stamp, "runs_code_fingerprint": "0123456789abcdef"}))
    before = (published / "report.md").read_text()
    assert publish.main(["--rerender"]) == 1
    assert "is not that of commit" in capsys.readouterr().err
    assert (published / "report.md").read_text() == before


def test_rerender_refuses_uncommitted_code(published: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "src" / "armrepro" / "arm" / "model.py").write_text("K = 2\n")
    assert publish.main(["--rerender"]) == 1
    assert "uncommitted changes" in capsys.readouterr().err


def test_publish_refuses_runs_of_a_dirty_tree_unless_a_clean_commit_gives_their_fingerprint(
        study: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    meta = json.loads((study / "eval" / "meta.json").read_text())
    (study / "eval" / "meta.json").write_text(json.dumps({**meta, "git_commit": "abc1234-dirty",
                                                          "code_fingerprint": "0123456789abcdef"}))
    assert publish.main([]) == 1
    assert "trained from an uncommitted tree (abc1234-dirty)" in capsys.readouterr().err
    assert not (tmp_path / "results" / "paper").exists()
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=tmp_path).stdout.strip()
    # the fingerprint the runs recorded is the one the current code has (publish checks that too)
    (study / "eval" / "meta.json").write_text(json.dumps({**meta, "git_commit": "abc1234-dirty"}))
    monkey = pytest.MonkeyPatch()
    monkey.setattr(publish, "commit_fingerprint", lambda repo, commit: (meta["code_fingerprint"], head))
    try:
        assert publish.main([]) == 0
    finally:
        monkey.undo()
    stamp = json.loads((tmp_path / "results" / "paper" / "stamp.json").read_text())
    assert stamp["git_commit"] == head and stamp["runs_git_commit"] == "abc1234-dirty"
    assert "matched by the code fingerprint" in (tmp_path / "results" / "paper" / "STAMP.md").read_text()


def test_publish_with_allow_dirty_says_so_first(study: Path, tmp_path: Path) -> None:
    meta = json.loads((study / "eval" / "meta.json").read_text())
    (study / "eval" / "meta.json").write_text(json.dumps({**meta, "git_commit": "abc1234-dirty"}))
    assert publish.main(["--allow-dirty"]) == 0
    lines = (tmp_path / "results" / "paper" / "STAMP.md").read_text().splitlines()
    assert lines[2].startswith("- **published with --allow-dirty")


def test_training_records_a_digest_of_an_uncommitted_diff(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from armrepro.runs import identity

    pkg = tmp_path / "src" / "armrepro"
    pkg.mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "-c", "user.email=a@b", "-c", "user.name=a", "add", "-A")
    _git(tmp_path, "-c", "user.email=a@b", "-c", "user.name=a", "commit", "-qm", "c")
    monkeypatch.setattr(identity, "_package_root", lambda: pkg)
    clean = identity.library_versions()
    assert not clean["git_commit"].endswith("-dirty") and "git_diff_sha256" not in clean
    (pkg / "a.py").write_text("x = 2\n")
    one = identity.library_versions()
    (pkg / "a.py").write_text("x = 3\n")
    other = identity.library_versions()
    assert one["git_commit"].endswith("-dirty") and one["git_diff_sha256"] != other["git_diff_sha256"]


def _compare_tables(study: Path, fingerprint: str) -> None:
    """A backend-compare stage's tables in ``study``: the study's own runs relabelled as reference runs."""
    out = study / "backend_compare"
    out.mkdir(exist_ok=True)
    runs = pd.read_csv(study / "eval" / "runs.csv")
    runs = runs[runs["her"].astype(str) == "True"].assign(backend="sb3")
    runs.to_csv(out / "runs.csv", index=False)
    curves = pd.read_csv(study / "eval" / "curves.csv")
    curves[curves["her"].astype(str) == "True"].to_csv(out / "curves.csv", index=False)
    (out / "meta.json").write_text(json.dumps({"strength": 1.0, "reference_root": "outputs/runs/paper-reference",
                                               "evaluated_runs": len(runs), "code_fingerprint": fingerprint,
                                               "git_commit": "abc"}))


def test_rerender_takes_a_later_stage_of_the_same_code(published: Path, tmp_path: Path) -> None:
    stamp = json.loads((published / "stamp.json").read_text())
    study = tmp_path / "outputs" / "paper" / "batched"
    _compare_tables(study, stamp["runs_code_fingerprint"])
    assert "Not available" in publish._section((published / "report.md").read_text(), "## Training backends")
    assert publish.main(["--rerender", "--stage-from", str(study), "--stage", "backend_compare"]) == 0
    sec = publish._section((published / "report.md").read_text(), "## Training backends")
    assert "Not available" not in sec and "reference (sb3)" in sec
    assert "`backend_compare/` added on" in (published / "STAMP.md").read_text()
    assert (published / "backend_compare" / "runs.csv").is_file()


def test_rerender_refuses_a_later_stage_of_other_code(published: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "outputs" / "paper" / "batched"
    _compare_tables(study, "0123456789abcdef")
    assert publish.main(["--rerender", "--stage-from", str(study), "--stage", "backend_compare"]) == 1
    assert "the backend_compare stage's runs are of code" in capsys.readouterr().err
