"""Joining one readings study's tables from two stage runs at disjoint strengths (armrepro.publish.study_join)."""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from armrepro.publish.study_join import budget, join_entries, join_meta, join_tables, joined_meta, kept_parts

JOIN, REPLACE = [True], [False]  # a one-part study's part kept beside the later one, or superseded by it


def _entry(name: str, *overrides: str, n_runs: int = 32) -> dict:
    return {"name": name, "study": f"outputs/sensitivity/paper/batched/{name}", "overrides": list(overrides),
            "n_runs": n_runs}


def test_budget_reads_seeds_strengths_and_the_rest() -> None:
    assert budget(["seed=range(0,8)", "strength=1.0,0.5", "reading=[joint-damping]"]) == (
        8, frozenset({0.5, 1.0}), ("reading=[joint-damping]",))
    assert budget(["reading=[a,b]"]) == (None, None, ("reading=[a,b]",))
    assert budget(None) == (None, None, ())


@pytest.mark.parametrize(("old", "new", "action"), [
    # the same reading, same seeds, other strengths: joined
    (("seed=range(0,8)", "strength=1.0", "reading=[x]"), ("seed=range(0,8)", "strength=0.5", "reading=[x]"), JOIN),
    # more seeds at every published strength and more: replaced
    (("seed=range(0,8)", "strength=1.0"), ("seed=range(0,16)", "strength=0.5,1.0"), REPLACE),
    # the whole grid (a combination) covers anything
    (("seed=range(0,8)", "strength=1.0", "reading=[x]"), ("reading=[x]",), REPLACE),
    # a study without overrides (whole grid) replaced by another whole grid
    ((), (), REPLACE),
    # other strengths on more seeds: joined, each part with its own seeds
    (("seed=range(0,8)", "strength=1.0"), ("seed=range(0,16)", "strength=0.5"), JOIN),
])
def test_kept_parts_joins_or_replaces(old: tuple, new: tuple, action: list) -> None:
    assert kept_parts(_entry("x", *old), _entry("x", *new)) == action


@pytest.mark.parametrize(("old", "new"), [
    # fewer seeds at the same strength would drop published runs
    (("seed=range(0,16)", "strength=1.0"), ("seed=range(0,8)", "strength=1.0")),
    # other strengths of another reading (the same table directory): not the same study
    (("seed=range(0,8)", "strength=1.0", "reading=[x]"), ("seed=range(0,8)", "strength=0.5", "reading=[x,y]")),
    # overlapping strengths, neither covering the other
    (("seed=range(0,8)", "strength=0.5,1.0"), ("seed=range(0,8)", "strength=0.75,1.0")),
])
def test_kept_parts_refuses_what_would_drop_published_runs(old: tuple, new: tuple) -> None:
    with pytest.raises(ValueError, match="drop published runs"):
        kept_parts(_entry("x", *old), _entry("x", *new))


def test_join_entries_unions_strengths_and_counts_runs() -> None:
    old = _entry("joint-damping", "seed=range(0,8)", "strength=1.0", "reading=[joint-damping]")
    new = _entry("joint-damping", "seed=range(0,8)", "strength=0.5", "reading=[joint-damping]")
    e = join_entries(old, new, kept_parts(old, new))
    assert e["overrides"] == ["seed=range(0,8)", "strength=0.5,1.0", "reading=[joint-damping]"]
    assert e["n_runs"] == 64 and [p["overrides"] for p in e["parts"]] == [old["overrides"], new["overrides"]]
    assert budget(e["overrides"])[1] == frozenset({0.5, 1.0})


def test_a_later_stage_run_supersedes_only_the_parts_it_covers() -> None:
    """8 seeds at 100 %, then 8 at 50 % (joined), then 16 at 100 %: the 100 % part goes, the 50 % part stays."""
    first = _entry("x", "seed=range(0,8)", "strength=1.0", "reading=[x]")
    second = _entry("x", "seed=range(0,8)", "strength=0.5", "reading=[x]")
    third = _entry("x", "seed=range(0,16)", "strength=1.0", "reading=[x]", n_runs=64)
    both = join_entries(first, second, kept_parts(first, second))
    assert kept_parts(both, third) == [False, True]
    e = join_entries(both, third, kept_parts(both, third))
    assert [p["overrides"] for p in e["parts"]] == [second["overrides"], third["overrides"]]
    assert e["n_runs"] == 96 and e["overrides"] == ["strength=0.5,1.0", "reading=[x]"]  # seeds differ by part
    # a study covering both parts replaces the joined one
    assert kept_parts(both, _entry("x", "seed=range(0,8)", "strength=0.5,1.0", "reading=[x]")) == [False, False]
    # fewer seeds than a published part at its strength: refused
    with pytest.raises(ValueError, match="drop published runs"):
        kept_parts(e, _entry("x", "seed=range(0,8)", "strength=1.0", "reading=[x]"))


def test_joined_meta_keeps_each_part_and_drops_a_superseded_one() -> None:
    m1, m2, m3 = ({"n_runs": 32, "git_commit": c} for c in ("a", "b", "c"))
    both = joined_meta(m1, [True], m2, None)
    assert both["n_runs"] == 64 and both["parts"] == [m1, m2]
    # the first part superseded by a third stage run: the counts are the kept part's and the new one's
    again = joined_meta(both, [False, True], m3, None)
    assert again["n_runs"] == 64 and again["parts"] == [m2, m3] and again["joined_values"] == {"git_commit": ["b", "c"]}
    with pytest.raises(ValueError, match="2 parts"):
        joined_meta(both, [True], m3, None)


def test_join_meta_adds_counts_concatenates_lists_and_keeps_what_differs() -> None:
    a = {"n_runs": 32, "stage_wall_s": 40.5, "partial": False, "missing_runs": [], "bad_inputs": ["r1"],
         "radius": 0.075, "git_commit": "aaa", "overrides": ["strength=1.0"]}
    b = {"n_runs": 32, "stage_wall_s": 41.0, "partial": True, "missing_runs": ["m"], "bad_inputs": [],
         "radius": 0.075, "git_commit": "bbb", "overrides": ["strength=0.5"], "new_key": 1}
    m = join_meta(a, b, ["strength=0.5,1.0"])
    assert m["n_runs"] == 64 and m["stage_wall_s"] == 81.5 and m["partial"] is True
    assert m["missing_runs"] == ["m"] and m["bad_inputs"] == ["r1"] and m["radius"] == 0.075
    assert m["overrides"] == ["strength=0.5,1.0"] and m["new_key"] == 1
    assert m["git_commit"] == "bbb" and m["joined_values"] == {"git_commit": ["aaa", "bbb"]}
    # a third stage run keeps the first two values
    assert join_meta(m, {**b, "git_commit": "ccc"})["joined_values"] == {"git_commit": ["aaa", "bbb", "ccc"]}


def _study(d: Path, strength: float, seeds: int, gz: bool = False) -> None:
    (d / "eval").mkdir(parents=True)
    rows = pd.DataFrame({"algo": "td3", "her": False, "strength": strength, "seed": range(seeds),
                         "fraction_success": [0.1 * s for s in range(seeds)]})
    text = rows.to_csv(index=False)
    if gz:
        (d / "eval" / "runs.csv.gz").write_bytes(gzip.compress(text.encode(), mtime=0))
    else:
        (d / "eval" / "runs.csv").write_text(text)
    (d / "eval" / "meta.json").write_text(json.dumps({"n_runs": seeds, "expected_runs": seeds, "partial": False}))
    (d / "behaviour").mkdir()
    (d / "behaviour" / "counts.csv").write_text(f"strength,label,n_runs\n{strength},reaching,{seeds}\n")


def test_join_tables_keeps_every_row_of_both_stage_runs(tmp_path: Path) -> None:
    old, new = tmp_path / "old", tmp_path / "new"
    _study(old, 1.0, 8, gz=True)  # published gzipped
    _study(new, 0.5, 8)
    (new / "coactivation").mkdir()
    (new / "coactivation" / "runs.csv").write_text("strength,seed\n0.5,0\n")  # only the later run has it
    left = join_tables(old, new, new, ["seed=range(0,8)", "strength=0.5,1.0"], [True], frozenset({0.5}),
                       gzip_above=2**20, max_bytes=2**30)
    assert left == [] and not (tmp_path / "new.joining").exists()
    runs = pd.read_csv(new / "eval" / "runs.csv")
    assert sorted(runs["strength"].unique()) == [0.5, 1.0] and len(runs) == 16
    assert runs.iloc[0]["strength"] == 1.0  # the published rows first
    meta = json.loads((new / "eval" / "meta.json").read_text())
    assert meta["n_runs"] == 16 and meta["expected_runs"] == 16
    assert (new / "behaviour" / "counts.csv").read_text().splitlines() == [
        "strength,label,n_runs", "1.0,reaching,8", "0.5,reaching,8"]
    assert (new / "coactivation" / "runs.csv").read_text() == "strength,seed\n0.5,0\n"


def test_join_tables_gzips_large_tables_and_unions_differing_columns(tmp_path: Path) -> None:
    old, new = tmp_path / "old", tmp_path / "new"
    _study(old, 1.0, 50)
    _study(new, 0.5, 50)
    (old / "eval" / "curves.csv").write_text("strength,a\n1.0,1\n")
    (new / "eval" / "curves.csv").write_text("strength,b\n0.5,2\n")  # a later column: the union of both
    join_tables(old, new, tmp_path / "out", None, [True], frozenset({0.5}), gzip_above=100, max_bytes=2**30)
    out = tmp_path / "out" / "eval"
    assert (out / "runs.csv.gz").is_file() and not (out / "runs.csv").exists()
    assert len(pd.read_csv(out / "runs.csv.gz")) == 100
    curves = pd.read_csv(out / "curves.csv")
    assert list(curves.columns) == ["strength", "a", "b"] and curves["strength"].tolist() == [1.0, 0.5]


def test_join_tables_drops_the_rows_a_later_stage_run_supersedes(tmp_path: Path) -> None:
    """A published study at 50 % and 100 % (8 seeds), then 16 seeds at 100 %: the old 100 % rows go."""
    old, new, first = tmp_path / "old", tmp_path / "new", tmp_path / "first"
    _study(first, 1.0, 8)
    _study(new, 0.5, 8)
    join_tables(first, new, old, None, [True], frozenset({0.5}), gzip_above=2**20, max_bytes=2**30)
    shutil.rmtree(new)
    _study(new, 1.0, 16)
    (old / "extra").mkdir()
    (old / "extra" / "runs.csv").write_text("strength,seed\n1.0,0\n0.5,0\n")  # only the published study has it
    join_tables(old, new, new, None, [False, True], frozenset({1.0}), gzip_above=2**20, max_bytes=2**30)
    runs = pd.read_csv(new / "eval" / "runs.csv")
    assert runs["strength"].tolist() == [0.5] * 8 + [1.0] * 16
    meta = json.loads((new / "eval" / "meta.json").read_text())
    assert meta["n_runs"] == 24 and [p["n_runs"] for p in meta["parts"]] == [8, 16]
    assert (new / "extra" / "runs.csv").read_text() == "strength,seed\n0.5,0\n"
