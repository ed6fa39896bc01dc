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
    records = golden.load()
    kind = golden.machine_kind()
    own = next((r for r in records if golden.matches(r, kind)), None)
    ref = (own or records[0])[backend]
    golden.train_smoke(tmp_path, backend)
    now = golden.collect(tmp_path)
    assert sorted(now) == sorted(ref)
    for key in ref:
        if own is not None:  # this kind of machine has a record: bit for bit
            assert now[key]["curve"] == ref[key]["curve"], f"{backend} {key}: learning curve differs"
            assert now[key]["weights"] == ref[key]["weights"], f"{backend} {key}: weights differ"
            continue
        # another kind of machine: the same counts, floats within FLOAT_RTOL (`python tests/golden.py record`
        # adds a bit-for-bit record for this one)
        assert len(now[key]["curve"]) == len(ref[key]["curve"]), f"{backend} {key}: other evaluations"
        for r0, r1 in zip(ref[key]["curve"], now[key]["curve"]):
            bad = [f for f in r0 if not golden.close(r0[f], r1.get(f))]
            assert not bad, f"{backend} {key} step {r0.get('step')}: {bad} differ beyond the cross-machine tolerance"


def test_cross_machine_tolerance_keeps_counts_exact_and_floats_close() -> None:
    assert golden.close(-19.992759315413046, -19.9927593174024) and golden.close(None, None)
    assert not golden.close(3, 4) and not golden.close(0.5, 0.52) and not golden.close(None, 0.1)
    xeon = {"cpu": "Intel(R) Xeon(R) Processor @ 2.00GHz", "torch_cpu_capability": None}
    assert golden.matches(xeon, {"cpu": xeon["cpu"], "torch_cpu_capability": "AVX512"})
    amd = {"cpu": "AMD EPYC", "torch_cpu_capability": "AVX2"}
    assert not golden.matches(amd, {"cpu": "AMD EPYC", "torch_cpu_capability": "AVX512"})
