"""Stage inputs checked against their schema; failed stages leave the previous outputs and nothing else.

A truncated, cut, garbage or incomplete learning curve, a truncated ``model.zip`` and a truncated or
byte-flipped MCAP log each stop the stage that reads them, naming the run and the file, and leave
that stage's previous outputs byte for byte (and no temporary directory). With
``--allow-bad-inputs`` the stage skips the run, counts it in ``meta.json``, and the report lists it
at its top. The trained runs are the session's two smoke runs (``smoke_her_runs``), copied per test.
"""

from __future__ import annotations

import json
import shutil
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers import figure_links, write_eval_log, write_study_plan

from armrepro.logs import recover
from armrepro.logs.complete import IncompleteLogError, read_complete_log
from armrepro.publish import tables
from armrepro.runs import layout
from armrepro.stages import coactivation, evaluate, report, shrink_target
from armrepro.study.expand import expand_grid
from armrepro.stages.inputs import BadInputError, read_curve
from armrepro.stages.staging import OLD_TAG, TMP_TAG, staged

REPO = Path(__file__).resolve().parents[1]
#: the grid of the shared runs: DDPG-HER and TD3-HER, strength 1.0, seed 0 (in this order)
GRID = ["--override", "her=true", "--override", "strength=1.0", "--override", "seed=0"]
DDPG = "algo=ddpg/her=True/strength=1.0/seed=0"
TD3 = "algo=td3/her=True/strength=1.0/seed=0"


# --- corrupting files --------------------------------------------------------------------------
def cut(path: Path, keep: int) -> None:
    """Keep the first ``keep`` bytes of ``path``."""
    path.write_bytes(path.read_bytes()[:keep])


def flip_in_first_chunk(path: Path) -> None:
    """Flip one byte in the middle of the first Chunk record's compressed data of an MCAP file."""
    data = bytearray(path.read_bytes())
    pos = 8  # after the magic: records of opcode (1 byte), length (uint64 LE), content
    while pos < len(data):
        opcode, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if opcode == 0x06:  # Chunk
            data[pos + 9 + length // 2] ^= 0xFF
            path.write_bytes(bytes(data))
            return
        pos += 9 + length
    raise AssertionError(f"{path}: no chunk record")


def drop_row(path: Path, index: int) -> None:
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[: index + 1] + lines[index + 2:]))  # line 0 is the header


CURVE_DAMAGE: dict[str, Callable[[Path], None]] = {
    "truncated at a row end": lambda p: p.write_text("".join(p.read_text().splitlines(keepends=True)[:-1])),
    "cut mid-row": lambda p: cut(p, p.stat().st_size - 5),
    "garbage bytes": lambda p: p.write_bytes(bytes(range(256)) * 4),
    "a missing evaluation point": lambda p: drop_row(p, 1),
}


# --- the shared runs and a study evaluated from them --------------------------------------------
def write_params(path: Path) -> Path:
    """The repository's params.yaml for a fast smoke study (1 worker, 3 reaches, 2 radii)."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params.update(profile="smoke", backend="sb3")
    params["workers"]["jobs"] = 1
    params["evaluate"]["n-reaches"] = 3
    params["shrink_target"].update({"n-reaches": 2, "radii": [0.075, 0.025]})
    params["report"]["dpi"] = 30
    path.write_text(yaml.safe_dump(params))
    return path


def study_of(outputs: Path) -> Path:
    return outputs / "smoke" / "sb3"


def pretend_successful(outputs: Path) -> None:
    """Coactivation reads the logs of controllers above min-success only; the smoke controllers reach
    nothing, so their evaluate row is set to full success (the logs themselves stay as written)."""
    path = at(outputs, tables.EVAL_RUNS)
    runs = pd.read_csv(path)
    runs["fraction_success"] = 1.0
    runs.to_csv(path, index=False)


def at(outputs: Path, table: Path) -> Path:
    return study_of(outputs) / Path(table).relative_to(tables.OUTPUTS)


class Study:
    """Stage command lines over an outputs root (the shared runs under ``runs/smoke/sb3``)."""

    def __init__(self, outputs: Path, params: Path) -> None:
        self.outputs, self.params = outputs, params
        self.study = study_of(outputs)

    def args(self, *extra: str, runs: bool = True) -> list[str]:
        where = ["--outputs", str(self.outputs), *GRID] if runs else ["--study", str(self.study)]
        return ["--params", str(self.params), *where, *extra]

    def run_dir(self, relpath: str) -> Path:
        return self.outputs / "runs" / "smoke" / "sb3" / relpath

    def eval_log(self, relpath: str) -> Path:
        return at(self.outputs, tables.EVAL_LOGS) / f"{relpath}.mcap"

    def evaluate(self, *extra: str) -> None:
        evaluate.main(self.args(*extra))

    def shrink(self, *extra: str) -> None:
        shrink_target.main(self.args(*extra))

    def coactivation(self, *extra: str) -> None:
        coactivation.main(self.args(*extra, runs=False))

    def report(self, *extra: str) -> int:
        return report.main(self.args(*extra, runs=False))


@pytest.fixture(scope="session")
def evaluated(smoke_her_runs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Study:
    """The shared runs with every stage run once on them (the previous outputs of each test)."""
    base = tmp_path_factory.mktemp("stage_inputs")
    s = Study(base / "outputs", write_params(base / "params.yaml"))
    for rd in smoke_her_runs.values():
        shutil.copytree(rd, s.outputs / "runs" / "smoke" / rd.relative_to(rd.parents[4]))
    write_study_plan(s.outputs, "smoke", "sb3", *GRID[1::2])  # its sweep's plan (GRID's overrides)
    s.evaluate()
    s.shrink()
    pretend_successful(s.outputs)
    s.coactivation()
    return s


@pytest.fixture
def study(evaluated: Study, tmp_path: Path) -> Study:
    """A private copy of :func:`evaluated` (runs and stage outputs)."""
    shutil.copytree(evaluated.outputs, tmp_path / "outputs")
    return Study(tmp_path / "outputs", evaluated.params)


def snapshot(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def leftovers(study: Path) -> list[str]:
    return [p.name for p in study.rglob("*") if TMP_TAG in p.name or OLD_TAG in p.name or p.suffix == ".part"]


def assert_refused(call: Callable[[], object], run: str, file: Path, out: Path) -> str:
    """``call`` exits naming ``run`` and ``file``; ``out`` (a stage's outputs) is byte for byte as before."""
    before = snapshot(out)
    assert before, f"{out}: no previous outputs to compare"
    with pytest.raises(SystemExit) as exc:
        call()
    msg = str(exc.value.code)
    assert f"unreadable input of run {run}" in msg and file.as_posix() in msg, msg
    assert "--allow-bad-inputs" in msg
    assert snapshot(out) == before
    assert leftovers(out.parent) == []
    return msg


def meta(path: Path) -> dict:
    return json.loads(path.read_text())


# --- learning curves ---------------------------------------------------------------------------
@pytest.mark.parametrize("damage", sorted(CURVE_DAMAGE))
def test_evaluate_stops_on_a_bad_curve(study: Study, damage: str) -> None:
    curve = study.run_dir(TD3) / layout.CURVE_FILE  # the second run: the first one's log is already written
    CURVE_DAMAGE[damage](curve)
    msg = assert_refused(study.evaluate, TD3, curve, at(study.outputs, tables.EVAL_DIR))
    assert "UnicodeDecodeError" not in msg


def _one_run(study: Study, relpath: str):
    (run,) = [r for r in expand_grid("smoke", ["backend=sb3", "her=true", "strength=1.0", "seed=0",
                                               f"out_root={study.outputs / 'runs' / 'smoke'}"])
              if r.key.relpath == relpath]
    return run


@pytest.mark.parametrize("edit, why", [
    (lambda df: df.assign(mean_return=df["mean_return"].where(df["step"] != 200, np.inf)), "not finite"),
    (lambda df: df.assign(wall_s=float("nan")), "wall_s = nan"),
    (lambda df: df.assign(ttt_median=0.3), "NaN exactly when no reach succeeded"),
    (lambda df: df.assign(n_reaches=99), "n_eval_reaches"),
    (lambda df: df.drop(columns="cpu_s"), "columns"),
    (lambda df: df.assign(step=df["step"].astype(str) + "x"), "non-numbers"),
    (lambda df: pd.concat([df, df.tail(1)]), "evaluation steps"),
])
def test_read_curve_checks_the_schema(study: Study, edit, why: str) -> None:
    run = _one_run(study, DDPG)
    assert read_curve(run)["step"].tolist() == [0, 200, 400]  # the smoke profile's evaluation points
    path = run.run_dir / layout.CURVE_FILE
    edit(pd.read_csv(path)).to_csv(path, index=False)
    with pytest.raises(BadInputError, match=why) as exc:
        read_curve(run)
    assert (exc.value.bad.run, exc.value.bad.file) == (DDPG, path.as_posix())


# --- models and the run's own evaluation log --------------------------------------------------------
def test_evaluate_stops_on_a_truncated_model(study: Study) -> None:
    model = study.run_dir(TD3) / layout.MODEL_FILE
    cut(model, model.stat().st_size // 2)
    assert_refused(study.evaluate, TD3, model, at(study.outputs, tables.EVAL_DIR))


@pytest.mark.parametrize("damage", ["truncated", "byte-flipped"])
def test_evaluate_stops_on_a_damaged_final_log(study: Study, damage: str) -> None:
    log = study.run_dir(TD3) / layout.EVAL_LOG_FILE
    cut(log, log.stat().st_size * 2 // 3) if damage == "truncated" else flip_in_first_chunk(log)
    assert_refused(study.evaluate, TD3, log, at(study.outputs, tables.EVAL_DIR))


def test_shrink_target_stops_on_a_truncated_model_unless_allowed(study: Study) -> None:
    model = study.run_dir(DDPG) / layout.MODEL_FILE
    cut(model, model.stat().st_size // 3)
    out = at(study.outputs, tables.SHRINK_DIR)
    assert_refused(study.shrink, DDPG, model, out)
    study.shrink("--allow-bad-inputs")
    m = meta(out / "meta.json")
    assert m["n_bad_inputs"] == 1 and m["bad_inputs"][0]["run"] == DDPG and m["evaluated_runs"] == 1
    assert m["bad_inputs"][0]["file"] == model.as_posix()
    assert set(pd.read_csv(out / "runs.csv")["algo"]) == {"td3"}
    assert leftovers(out.parent) == []


def test_evaluate_skips_a_bad_run_when_allowed(study: Study) -> None:
    curve = study.run_dir(TD3) / layout.CURVE_FILE
    CURVE_DAMAGE["garbage bytes"](curve)
    study.evaluate("--allow-bad-inputs")
    out = at(study.outputs, tables.EVAL_DIR)
    m = meta(out / "meta.json")
    assert m["n_bad_inputs"] == 1 and m["evaluated_runs"] == 1 and m["expected_runs"] == 2
    assert (m["bad_inputs"][0]["run"], m["bad_inputs"][0]["file"]) == (TD3, curve.as_posix())
    assert "not a text CSV" in m["bad_inputs"][0]["reason"]
    assert set(pd.read_csv(out / "runs.csv")["algo"]) == {"ddpg"}
    assert set(pd.read_csv(out / "curves.csv")["algo"]) == {"ddpg"}
    assert sorted(p.name for p in (out / "logs").rglob("*.mcap")) == ["seed=0.mcap"]
    assert not (out / "logs" / f"{TD3}.mcap").exists()


# --- done.json ------------------------------------------------------------------------------------
def test_a_flipped_byte_in_done_json_is_one_line_or_a_counted_skip(study: Study,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's UnicodeDecodeError at stages/grid.py: one line naming the file (exit 1, the previous outputs
    byte for byte); under --allow-bad-inputs the run is skipped with one line and counted in meta.json."""
    done = study.run_dir(TD3) / layout.DONE_FILE
    data = bytearray(done.read_bytes())
    data[3] ^= 0xC0
    done.write_bytes(bytes(data))
    out = at(study.outputs, tables.EVAL_DIR)
    before = snapshot(out)
    with pytest.raises(SystemExit) as exc:
        study.evaluate()
    msg = str(exc.value.code)
    assert msg.startswith(f"evaluate: {done}: not UTF-8 text") and "\n" not in msg and "--allow-bad-inputs" in msg
    assert snapshot(out) == before and leftovers(out.parent) == []
    capsys.readouterr()
    study.evaluate("--allow-bad-inputs")
    said = [line for line in capsys.readouterr().err.splitlines() if "done.json" in line]
    assert said == [f"evaluate: skipping {done}: not UTF-8 text (byte 3): a damaged done.json (--allow-bad-inputs)"]
    m = meta(out / "meta.json")
    assert m["n_bad_inputs"] == 1 and m["evaluated_runs"] == 1 and m["expected_runs"] == 2 and not m["partial"]
    assert (m["bad_inputs"][0]["run"], m["bad_inputs"][0]["file"]) == (TD3, done.as_posix())
    assert set(pd.read_csv(out / "runs.csv")["algo"]) == {"ddpg"}
    study.shrink("--allow-partial")  # --allow-partial alone: a missing run, as before
    m = meta(at(study.outputs, tables.SHRINK_DIR) / "meta.json")
    assert m["n_bad_inputs"] == 0 and m["partial"] and TD3 in m["missing_runs"][0]


def test_done_json_values_the_row_needs_are_checked(study: Study) -> None:
    """A done.json without the training cost the runs.csv row copies: a bad input naming it, not a KeyError."""
    done = study.run_dir(TD3) / layout.DONE_FILE
    record = json.loads(done.read_text())
    del record["wall_s"]
    done.write_text(json.dumps(record))
    msg = assert_refused(study.evaluate, TD3, done, at(study.outputs, tables.EVAL_DIR))
    assert "lacks wall_s" in msg and "KeyError" not in msg


# --- the evaluation logs coactivation reads ---------------------------------------------------------
@pytest.mark.parametrize("damage", ["truncated", "byte-flipped"])
def test_coactivation_stops_on_a_damaged_log(study: Study, damage: str) -> None:
    log = study.eval_log(TD3)
    cut(log, log.stat().st_size * 2 // 3) if damage == "truncated" else flip_in_first_chunk(log)
    assert_refused(study.coactivation, TD3, log, at(study.outputs, tables.COACT_DIR))


def test_coactivation_counts_a_skipped_log_when_allowed(study: Study) -> None:
    log = study.eval_log(DDPG)
    cut(log, log.stat().st_size // 2)
    full = meta(at(study.outputs, tables.COACT_META))
    study.coactivation("--allow-bad-inputs")
    m = meta(at(study.outputs, tables.COACT_META))
    assert (full["n_runs"], m["n_runs"], m["n_bad_inputs"]) == (2, 1, 1)
    assert m["bad_inputs"][0]["run"] == DDPG and m["bad_inputs"][0]["file"] == log.as_posix()
    steps = read_complete_log(study.eval_log(TD3)).steps
    assert m["n_time_steps"] == int((steps["step"] >= 1).sum())  # the other run's steps only


# --- the report -------------------------------------------------------------------------------
def test_the_report_lists_every_skipped_input_at_its_top(study: Study, capsys: pytest.CaptureFixture) -> None:
    CURVE_DAMAGE["cut mid-row"](study.run_dir(TD3) / layout.CURVE_FILE)
    study.evaluate("--allow-bad-inputs")
    pretend_successful(study.outputs)
    cut(study.eval_log(DDPG), study.eval_log(DDPG).stat().st_size // 2)
    study.coactivation("--allow-bad-inputs")
    assert study.report("--allow-bad-inputs") == 0
    report_md, figures = at(study.outputs, tables.REPORT), at(study.outputs, tables.FIGURES)
    text = report_md.read_text()
    top = text[: text.index("Paper:")]
    assert "3 UNREADABLE INPUT(S) SKIPPED" in top
    for stage, run, name in (("evaluate", TD3, layout.CURVE_FILE), ("coactivation", DDPG, "seed=0.mcap"),
                             ("report", DDPG, "seed=0.mcap")):  # Fig 5 shows the DDPG run, the only one left
        line = next(x for x in top.splitlines() if x.startswith(f"> - {stage}: `{run}`"))
        assert name in line, line
    assert "PARTIAL RUN SET" not in top  # the skipped run is reported as skipped, not as missing
    links = figure_links(text)
    assert links and all((report_md.parent / link).is_file() for link in links)
    assert leftovers(study.study) == []
    # without the flag the report refuses the cut example log, and the report above stays as it is
    before = snapshot(figures), report_md.read_bytes()
    capsys.readouterr()
    assert study.report() == report.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"unreadable input of run {DDPG}" in err and study.eval_log(DDPG).as_posix() in err, err
    assert (snapshot(figures), report_md.read_bytes()) == before
    assert leftovers(study.study) == []


# --- the pieces ---------------------------------------------------------------------------------
def test_read_complete_log_refuses_anything_short_of_the_whole_file(tmp_path: Path) -> None:
    good = tmp_path / "good.mcap"
    write_eval_log(good, 1.0, seed=0, n_reaches=3, n_steps=20)
    assert len(read_complete_log(good, n_reaches=3).reaches) == 3
    with pytest.raises(IncompleteLogError, match=r"summaries \[0, 1, 2\] \(3\) are not reaches 0 \.\. 3"):
        read_complete_log(good, n_reaches=4)
    damaged = {"cut": lambda p: cut(p, p.stat().st_size // 2), "flipped": flip_in_first_chunk,
               "empty": lambda p: p.write_bytes(b""), "garbage": lambda p: p.write_bytes(b"\x00" * 64)}
    for name, damage in damaged.items():
        p = tmp_path / f"{name}.mcap"
        shutil.copy(good, p)
        damage(p)
        with pytest.raises(IncompleteLogError, match=str(p)):
            read_complete_log(p)
    salvaged = tmp_path / "salvaged.mcap"
    recover(tmp_path / "cut.mcap", salvaged)
    with pytest.raises(IncompleteLogError, match="salvaged by recover"):
        read_complete_log(salvaged)
    with pytest.raises(IncompleteLogError, match="no such reach log"):
        read_complete_log(tmp_path / "absent.mcap")


def test_staged_outputs_replace_the_old_only_on_success(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    out.mkdir()
    (out / "old.csv").write_text("old")
    with pytest.raises(RuntimeError, match="boom"):
        with staged(out) as (tmp,):
            tmp.mkdir()
            (tmp / "half.csv").write_text("half")
            raise RuntimeError("boom")
    assert [p.name for p in tmp_path.iterdir()] == ["eval"] and (out / "old.csv").read_text() == "old"
    with staged(out) as (tmp,):
        tmp.mkdir()
        (tmp / "new.csv").write_text("new")
        assert not (out / "new.csv").exists()  # nothing is visible before the block ends
    assert [p.name for p in tmp_path.iterdir()] == ["eval"] and [p.name for p in out.iterdir()] == ["new.csv"]
    # a stage killed before or between the renames: its temporary copy goes, the old outputs come back
    dead = 2 ** 22 + 12345  # above the default pid_max: no such process
    (tmp_path / f"eval{TMP_TAG}{dead}").mkdir()
    out.rename(tmp_path / f"eval{OLD_TAG}{dead}")
    with pytest.raises(SystemExit):
        with staged(out):
            raise SystemExit(1)
    assert [p.name for p in tmp_path.iterdir()] == ["eval"] and (out / "new.csv").read_text() == "new"


def _mark_or_fail(args: tuple[Path, int]) -> int:
    """A per-run function for the pool: item 1 has a bad input, every other one takes 0.2 s."""
    import time

    from armrepro.stages.inputs import BadInput

    root, i = args
    (root / f"ran-{i}").touch()
    if i == 1:
        raise BadInputError(BadInput(f"run-{i}", "curve.csv", "cut"))
    time.sleep(0.2)
    return i


def test_a_bad_input_in_a_worker_stops_the_pool_at_once(tmp_path: Path) -> None:
    from armrepro.stages.inputs import map_checked

    with pytest.raises(SystemExit, match="unreadable input of run run-1:\n  curve.csv: cut"):
        map_checked("evaluate", _mark_or_fail, [(tmp_path, i) for i in range(40)], jobs=2)
    assert len(list(tmp_path.glob("ran-*"))) < 20  # the queued runs were cancelled, not all run
