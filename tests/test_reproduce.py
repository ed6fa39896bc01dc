"""Equivalent fingerprints (armrepro.runs.equivalence) and the retraining of published seeds
(armrepro.publish.reproduce): the evidence that a refactor of the training path changed no number."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from armrepro.publish import reproduce
from armrepro.runs import equivalence, identity
from armrepro.runs.equivalence import Equivalence, equivalence_class, same_code

TABLE = (Equivalence("b", "a", "c1", "golden"), Equivalence("c", "b", "c2", "golden"), Equivalence("y", "x", "c3", "g"))


def test_equivalence_is_symmetric_and_transitive_and_missing_is_never_the_same() -> None:
    assert equivalence_class("a", TABLE) == {"a", "b", "c"} == equivalence_class("c", TABLE)
    assert equivalence_class("x", TABLE) == {"x", "y"} and equivalence_class("z", TABLE) == {"z"}
    assert same_code("a", "c", TABLE) and same_code("c", "a", TABLE) and same_code("z", "z", TABLE)
    assert not same_code("a", "x", TABLE) and not same_code(None, None, TABLE) and not same_code("", "", TABLE)
    assert not same_code("a", None, TABLE) and not same_code(3, 3, TABLE)


def test_a_run_of_an_equivalent_fingerprint_is_not_stale(monkeypatch: pytest.MonkeyPatch) -> None:
    now = identity.code_fingerprint()["id"]
    done = {"config_hash": "h", "code_fingerprint": "0123456789abcdef"}
    assert "other code" in (identity.stale_reason(done, "h") or "")
    monkeypatch.setattr(equivalence, "EQUIVALENT", (Equivalence(now, "0123456789abcdef", "c", "proof"),))
    assert identity.stale_reason(done, "h") is None
    assert "another config" in (identity.stale_reason(done, "other") or "")  # the config hash still counts


def _curve(**change: float) -> pd.DataFrame:
    rows = [{"step": 0, "n_reaches": 100, "fraction_success": 0.09, "ttt_median": 0.0, "ttt_q25": 0.0,
             "ttt_q75": 0.0, "mean_return": -16.03986932217804},
            {"step": 15000, "n_reaches": 100, "fraction_success": 0.0, "ttt_median": math.nan,
             "ttt_q25": math.nan, "ttt_q75": math.nan, "mean_return": -11.675942969606822}]
    rows[1].update(change)
    return pd.DataFrame(rows)


def test_curves_compare_at_the_published_precision() -> None:
    published = _curve(mean_return=-11.67594297)  # what "%.10g" writes
    assert reproduce.compare_curves(published, _curve()) == (2, "")
    n, diff = reproduce.compare_curves(published, _curve(mean_return=-11.6759430))
    assert n == 2 and diff.startswith("step 15000, mean_return: published -11.67594297")
    assert "fraction_success" in reproduce.compare_curves(published, _curve(fraction_success=0.01))[1]
    assert "ttt_median" in reproduce.compare_curves(published, _curve(ttt_median=0.2))[1]  # NaN against a number
    assert reproduce.compare_curves(published, _curve().iloc[:1])[1] == "1 checkpoints, published 2"


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "armrepro.publish.reproduce", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600, check=False)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_retrained_smoke_seed_equals_its_published_curve_and_a_changed_value_is_named(tmp_path: Path) -> None:
    # a "published" smoke study of one condition, made from a smoke training
    first = tmp_path / "first"
    cmd = [sys.executable, "-m", "armrepro", "profile=smoke", "backend=batched", "algo=td3", "her=true",
           "strength=1.0", "seed=0", f"out_root={first}"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=600)
    lc = pd.read_csv(next(first.rglob("learning_curve.csv")))
    published = tmp_path / "results"
    (published / "eval").mkdir(parents=True)
    (published / "stamp.json").write_text(json.dumps({"profile": "smoke", "backend": "batched",
                                                      "runs_code_fingerprint": identity.code_fingerprint()["id"]}))
    curves = lc.assign(algo="td3", her=True, strength=1.0, seed=0, condition="TD3-HER")
    curves.to_csv(published / "eval" / "curves.csv", index=False, float_format="%.10g")
    done = _run("--results", str(published), "--out", str(tmp_path / "again"), "--jobs", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1/1 retrained seeds equal" in done.stdout and "add to armrepro" not in done.stdout  # same code
    report = json.loads((tmp_path / "again" / "reproduce.json").read_text())
    assert report["identical"] and report["runs"][0]["checkpoints"] == len(lc)
    # a published value that the code does not give is found and named (the finished run is reused)
    curves.loc[curves.index[-1], "mean_return"] += 1e-6
    curves.to_csv(published / "eval" / "curves.csv", index=False, float_format="%.10g")
    again = _run("--results", str(published), "--out", str(tmp_path / "again"), "--jobs", "1", cwd=tmp_path)
    assert again.returncode == 1 and "0/1 retrained seeds equal" in again.stdout
    assert f"step {int(lc['step'].iloc[-1])}, mean_return" in again.stdout
    shutil.rmtree(first)


def test_bad_arguments_are_one_line(tmp_path: Path) -> None:
    bad = _run("--results", str(tmp_path), cwd=tmp_path)
    assert bad.returncode == 1 and bad.stderr.count("\n") == 1 and "stamp.json: not found" in bad.stderr
