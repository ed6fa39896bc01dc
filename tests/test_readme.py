"""The README is a front page: short, the results near the top, the two first commands, and every moved section linked."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAX_LINES = 120  # non-empty lines
#: The README's former sections, each now a page of docs/ with these headings (and linked from the README).
MOVED = {
    "docs/quickstart.md": ["# First steps in detail"],
    "docs/cli.md": ["# Train controllers: the command line"],
    "docs/pipeline.md": ["# The pipeline"],
    "docs/timing.md": ["# How long it takes, and the benchmarks", "## Benchmarks"],
    "docs/controllers.md": ["## Export the actor to ONNX", "## Replay reaches: table, MCAP log, GIF",
                            "## Open a log in Foxglove", "## Sharing controllers"],
    "docs/layout.md": ["# What is here", "## The model", "## The task", "## Fidelity to the paper's software"],
    "docs/extending.md": ["# Plug in your own arm or algorithm"],
}


def _text() -> str:
    return README.read_text(encoding="utf-8")


def test_the_readme_is_short() -> None:
    n = sum(1 for line in _text().splitlines() if line.strip())
    assert n <= MAX_LINES, f"README.md has {n} non-empty lines (at most {MAX_LINES}): move a section into docs/"


def test_the_results_come_first_and_the_two_commands_stay() -> None:
    lines = _text().splitlines()
    begin = lines.index("<!-- results:begin -->")
    end = lines.index("<!-- results:end -->")
    assert begin < 25 < end and lines.index("## Quickstart") > end
    after = "\n".join(lines[end + 1:lines.index("## Quickstart")])
    assert "<!--fact:" in after  # the paragraph on the readings quotes its counts through markers
    commands = [line.split("#")[0].strip() for line in lines]
    assert "make run" in commands and "make test" in commands


def test_every_moved_section_is_a_linked_docs_page() -> None:
    text = _text()
    links = set(re.findall(r"\]\(([^)#\s]+)", text))
    own = {line.lstrip("#").strip() for line in text.splitlines() if line.startswith("#")}
    for page, headings in MOVED.items():
        assert page in links, f"README.md does not link {page}"
        body = (ROOT / page).read_text(encoding="utf-8").splitlines()
        for h in headings:
            assert h in body, f"{page}: no heading {h!r}"
            assert h.lstrip("#").strip() not in own, f"README.md still has the section {h!r}"
