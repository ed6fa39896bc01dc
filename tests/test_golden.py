"""Behaviour unchanged: the smoke grid of both backends equals, bit for bit, the record made before refactors.

The record (``tests/data/golden_smoke.json``, written by ``python tests/golden.py record``) holds
every run's learning curve without its timing columns and a sha256 of every policy tensor.
Re-record it only for a deliberate change of results, and say so in the commit.
"""

from __future__ import annotations

import json

import pytest

import golden


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("backend", golden.BACKENDS)
def test_smoke_grid_is_bit_identical_to_the_record(tmp_path, backend):
    ref = json.loads(golden.DATA.read_text())[backend]
    golden.train_smoke(tmp_path, backend)
    now = golden.collect(tmp_path)
    assert sorted(now) == sorted(ref)
    for key in ref:
        assert now[key]["curve"] == ref[key]["curve"], f"{backend} {key}: learning curve differs"
        assert now[key]["weights"] == ref[key]["weights"], f"{backend} {key}: weights differ"
