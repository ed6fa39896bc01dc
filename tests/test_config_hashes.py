"""Every published kind of run keeps its config hash and directory (the record of tests/config_hashes.py).

A refactor of the config (a field added, a default moved, a module split) must not change the hash of a
run that is already trained: the stages and publish would call every published run stale. A deliberate
change of results re-records the file and says so in the commit.
"""

from __future__ import annotations

import json

import pytest

import config_hashes


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_config_hashes_and_run_dirs_match_the_record() -> None:
    ref = json.loads(config_hashes.RECORD.read_text())
    now = config_hashes.collect()
    assert sorted(now) == sorted(ref)
    moved = [f"{study} {cond}: {ref[study][cond]} -> {now[study].get(cond)}"
             for study in ref for cond in ref[study] if now[study].get(cond) != ref[study][cond]]
    assert not moved, "config hash or run directory changed:\n" + "\n".join(moved[:20])
