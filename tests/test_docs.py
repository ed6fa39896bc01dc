"""The documentation: links resolve inside the repo, no reference to notes a clone does not have, and
``python -m armrepro.arm`` prints the arm a run uses."""

from __future__ import annotations

import re
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest

from armrepro.arm import ArmParams
from armrepro.arm.__main__ import main as arm_main

ROOT = Path(__file__).resolve().parents[1]
MARKDOWN = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Files and directories a clone has, whose text must not point at the project's private notes.
SCANNED = ["README.md", "pyproject.toml", "dvc.yaml", "params.yaml", "Makefile", "docs", "conf", "src", "tests",
           "benchmarks"]
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg", ".ini", ".json", ""}
#: Names of the design notes that lived outside the repository (built from pieces, so this file does not
#: match itself).
FORBIDDEN = [re.escape(s) for s in ("shared" + "/design", "shared" + "/paper", "/work" + "/shared")] + [
    re.escape(n) + r"\b" for n in ("arm" + "-model", "rl" + "-spec", "fidelity" + "-readings",
                                   "pipeline" + "-conventions", "perf" + "-notes")] + [
    re.escape("architecture" + ".md")]

LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^\s*(```|~~~)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")


def _prose_lines(text: str) -> list[str]:
    """The lines of a markdown text outside fenced code blocks, with inline code spans removed."""
    out, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            out.append(re.sub(r"`[^`]*`", "", line))
    return out


def github_slug(heading: str) -> str:
    """GitHub's anchor of a heading: markup dropped, lower case, punctuation removed, spaces -> '-'."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # links: their text
    text = text.replace("`", "").strip().lower()
    kept = []
    for ch in text:
        cat = unicodedata.category(ch)
        if ch in "-_ " or cat[0] in "LN" or cat == "Mn":
            kept.append("-" if ch == " " else ch)
    return "".join(kept)


def anchors(path: Path) -> set[str]:
    """Every heading anchor of a markdown file, with GitHub's -1, -2 suffixes for repeats."""
    seen: dict[str, int] = {}
    out = set()
    fenced = False
    for line in path.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        m = None if fenced else HEADING.match(line)
        if m:
            slug = github_slug(m.group(2))
            n = seen.get(slug, 0)
            out.add(slug if n == 0 else f"{slug}-{n}")
            seen[slug] = n + 1
    return out


def links(path: Path) -> list[str]:
    """The targets of the markdown links and images of a file (outside code)."""
    return [m.group(1) for line in _prose_lines(path.read_text(encoding="utf-8")) for m in LINK.finditer(line)]


def test_github_slug_rules() -> None:
    assert github_slug("Integration and sub-steps") == "integration-and-sub-steps"
    assert github_slug("Force-length, force-velocity, passive force") == "force-length-force-velocity-passive-force"
    assert github_slug("Algorithms: stable-baselines 2.10.0 settings on `SB3`") == \
        "algorithms-stable-baselines-2100-settings-on-sb3"
    assert github_slug("The +1 reward") == "the-1-reward"


def test_docs_exist_and_are_linked_from_the_readme() -> None:
    names = {p.name for p in MARKDOWN}
    assert {"model.md", "task.md", "algorithms.md", "fidelity.md"} <= names
    readme_links = set(links(ROOT / "README.md"))
    assert "docs/README.md" in readme_links
    index = set(links(ROOT / "docs" / "README.md"))
    assert {"model.md", "task.md", "algorithms.md", "fidelity.md"} <= index


@pytest.mark.parametrize("md", MARKDOWN, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(md: Path) -> None:
    """Every relative link names an existing file or directory inside the repo, and an anchor an existing heading."""
    bad = []
    for target in links(md):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):  # http(s), mailto: not fetched
            assert target.lower().startswith(("http://", "https://", "mailto:")), target
            continue
        path_part, _, anchor = target.partition("#")
        dest = md if path_part == "" else (md.parent / path_part).resolve()
        if not dest.is_relative_to(ROOT):
            bad.append(f"{target}: outside the repository")
        elif not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target}: no heading '#{anchor}' in {dest.relative_to(ROOT)}")
    assert not bad, f"{md.relative_to(ROOT)}: " + "; ".join(bad)


def _scanned_files() -> list[Path]:
    files = []
    for name in SCANNED:
        p = ROOT / name
        candidates = [p] if p.is_file() else sorted(p.rglob("*")) if p.is_dir() else []
        files += [f for f in candidates if f.is_file() and "__pycache__" not in f.parts
                  and not any(part.endswith(".egg-info") for part in f.parts)  # pip's build copy
                  and f.suffix in TEXT_SUFFIXES]
    return files


def test_no_reference_to_notes_outside_the_repo() -> None:
    """Nothing a clone has names the private design notes (a reader cannot open them): docs/ replaces them."""
    pattern = re.compile("|".join(FORBIDDEN))
    hits = []
    for f in _scanned_files():
        try:
            text = f.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if pattern.search(line):
                hits.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()[:100]}")
    assert not hits, "references to notes outside the repository (point at docs/ instead):\n" + "\n".join(hits)


# --- python -m armrepro.arm ---------------------------------------------------------------------
def _muscle_row(out: str, code: str) -> list[str]:
    row = next(line for line in out.splitlines() if line.split()[:1] == [code])
    return row.split()


def test_arm_command_prints_the_default_arm(capsys: pytest.CaptureFixture[str]) -> None:
    assert arm_main([]) == 0
    out = capsys.readouterr().out
    p = ArmParams()
    # the muscle table: code, expanded name, F_max at the run's strength, at strength 1, l_opt, V_max, arms
    row = _muscle_row(out, "TRIsh")
    assert row[1:4] == ["triceps", "short", "head"]
    assert float(row[4]) == pytest.approx(1555.28, abs=0.01) == float(row[5])
    assert float(row[6]) == pytest.approx(0.0877) and float(row[7]) == pytest.approx(0.877)
    assert [float(v) for v in row[8:10]] == [0.0, -0.025]
    assert "anterior deltoid" in out and "triceps long head" in out
    assert "T_act = 0.01 s, T_deact = 0.04 s" in out
    assert f"{p.upper_arm_length:.5f}" in out and f"{p.forearm_inertia:.6f}" in out  # segments
    assert "[0.0 deg, 140.0 deg]" in out and "[0.0 deg, 160.0 deg]" in out  # joint limits
    assert "20 forward-Euler sub-steps of 1 ms" in out
    assert "tendon slack" in out  # says why there is no tendon slack length


def test_arm_command_follows_strength_and_overrides(capsys: pytest.CaptureFixture[str]) -> None:
    assert arm_main(["strength=0.5", "arm.t_act=0.02", "arm.l_opt=[0.1,0.1,0.1,0.1,0.1,0.2]",
                     "env.n_sub=10"]) == 0
    out = capsys.readouterr().out
    row = _muscle_row(out, "AD")
    assert float(row[3]) == pytest.approx(2044.65 / 6, abs=0.01)  # half of one third of the deltoid
    assert float(row[4]) == pytest.approx(2044.65 / 3, abs=0.01)  # the strength-1 value beside it
    assert float(row[5]) == pytest.approx(0.1) and float(row[6]) == pytest.approx(1.0)  # V_max = 10 l_opt
    tril = _muscle_row(out, "TRIl")
    assert float(tril[6]) == pytest.approx(0.2) and float(tril[7]) == pytest.approx(2.0)
    assert "strength s = 0.5" in out and "T_act = 0.02 s" in out
    assert "10 forward-Euler sub-steps of 2 ms" in out
    assert "arm.joint_stops = rigid: rigid unilateral constraints" in out
    assert arm_main(["reading=[clamp-stops,joint-damping]"]) == 0
    out = capsys.readouterr().out
    assert "arm.joint_stops = clamp: MotorNet's clamp" in out and "joint viscous damping 1 N m s/rad" in out


@pytest.mark.parametrize("override, expect", [
    ("arm.no_such_key=1", "no_such_key"),
    ("strength=-1", "strength"),
    ("arm=no_such_arm", "no_such_arm"),
    ("arm.f_max=[1,2]", "arm.f_max"),
])
def test_arm_command_rejects_bad_overrides(capsys: pytest.CaptureFixture[str], override: str, expect: str) -> None:
    with pytest.raises(SystemExit) as exc:  # one line, exit status 1: the training CLI's (cli.overrides)
        arm_main([override])
    assert exc.value.code == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("python -m armrepro.arm: error:") and expect in captured.err


def test_arm_command_error_has_no_traceback() -> None:
    proc = subprocess.run([sys.executable, "-m", "armrepro.arm", "arm.no_such_key=1"], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr and "unknown config key 'arm.no_such_key'" in proc.stderr
