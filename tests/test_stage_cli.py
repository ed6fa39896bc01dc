"""Command lines: stage --help (name, defaults and their source, --profile), user errors, runs by name.

Fast: no training. The run lookup is checked on empty run directories made where the training
driver puts runs (``identity.run_dir_of`` of the training config).
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
import yaml

from armrepro.config import compose_config
from armrepro.controllers.named_run import RunNotFoundError, find_run, find_run_path, run_from_args, run_parser
from armrepro.runs import layout
from armrepro.runs.identity import run_dir_of

REPO = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((REPO / "params.yaml").read_text())
STAGES = ("evaluate", "shrink_target", "coactivation", "behaviour", "robustness", "report", "backend_compare",
          "train_reference", "extra_training", "sensitivity")


# --- stage --help -------------------------------------------------------------------------------
def _help(module: str, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.chdir(REPO)  # the repository's params.yaml gives the defaults
    with pytest.raises(SystemExit) as exc:
        importlib.import_module(module).main(["--help"])
    assert exc.value.code == 0
    return " ".join(capsys.readouterr().out.split())  # argparse wraps lines: compare word sequences


@pytest.mark.parametrize("stage", STAGES)
def test_stage_help_names_the_module_and_shows_profile_and_its_source(stage, capsys, monkeypatch) -> None:
    text = _help(f"armrepro.stages.{stage}", capsys, monkeypatch)
    assert text.startswith(f"usage: python -m armrepro.stages.{stage} ")
    assert ".py" not in text.split("options:")[0]  # not "usage: evaluate.py"
    assert "--profile PROFILE" in text
    assert f"(default: {PARAMS['profile']}, from params.yaml profile)" in text
    assert "(default: None)" not in text


def test_stage_help_shows_every_params_default_with_its_key(capsys, monkeypatch) -> None:
    text = _help("armrepro.stages.evaluate", capsys, monkeypatch)
    ev, jobs = PARAMS["evaluate"], PARAMS["workers"]["jobs"]
    assert f"(default: {ev['n-reaches']}, from params.yaml evaluate.n-reaches)" in text
    assert f"(default: {ev['radius']}, from params.yaml evaluate.radius)" in text
    assert f"(default: {jobs}, from params.yaml workers.jobs)" in text
    assert f"(default: {PARAMS['backend']}, from params.yaml backend)" in text
    allow = "on" if PARAMS["pipeline"]["allow-partial"] else "off"
    assert f"(default: {allow}, from params.yaml pipeline.allow-partial)" in text
    coact = _help("armrepro.stages.coactivation", capsys, monkeypatch)
    assert f"(default: {PARAMS['coactivation']['min-success']}, from params.yaml coactivation.min-success)" in coact
    assert "--study STUDY" in coact and "outputs/<profile>/<backend>[/<variant>]" in coact


def _status(main, argv: list[str]) -> int | str | None:
    """Exit status of a stage's main, which either returns it (report) or exits (the others)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("stage", ["coactivation", "behaviour", "report"])
def test_table_stages_take_profile_for_their_study(stage, tmp_path, capsys, monkeypatch) -> None:
    """coactivation and report read outputs/<profile>/<backend>: --profile chooses it, --study overrides it."""
    monkeypatch.chdir(REPO)
    main = importlib.import_module(f"armrepro.stages.{stage}").main
    outputs = tmp_path / "out"
    status = _status(main, ["--profile", "smoke", "--backend", "sb3", "--outputs", str(outputs)])
    captured = capsys.readouterr().err + str(status)
    assert status not in (0, None) and f"{outputs / 'smoke' / 'sb3' / 'eval' / 'runs.csv'} not found" in captured
    status = _status(main, ["--profile", "smoke", "--study", str(tmp_path / "elsewhere")])
    captured = capsys.readouterr().err + str(status)
    assert status not in (0, None) and f"{tmp_path / 'elsewhere' / 'eval' / 'runs.csv'} not found" in captured


# --- stage user errors: one message, no traceback -----------------------------------------------
@pytest.mark.parametrize("stage", STAGES)
def test_a_bad_profile_is_one_argparse_error(stage, capsys, monkeypatch) -> None:
    monkeypatch.chdir(REPO)
    with pytest.raises(SystemExit) as exc:
        importlib.import_module(f"armrepro.stages.{stage}").main(["--profile", "nope"])
    err = capsys.readouterr().err
    assert exc.value.code == 1 and err.count("\n") == 1, err  # one line, as every entry point's
    assert "--profile 'nope' is not a profile (there are: paper, quick, smoke" in err
    assert "Traceback" not in err and "Config search path" not in err


def test_an_unknown_backend_is_one_argparse_error(capsys, monkeypatch) -> None:
    from armrepro.stages.evaluate import main

    monkeypatch.chdir(REPO)
    with pytest.raises(SystemExit) as exc:
        main(["--backend", "gpu"])
    assert exc.value.code == 1 and "invalid choice: 'gpu'" in capsys.readouterr().err


def test_a_missing_runs_directory_is_one_message(tmp_path, monkeypatch) -> None:
    from armrepro.stages.shrink_target import main

    monkeypatch.chdir(REPO)
    with pytest.raises(SystemExit) as exc:
        main(["--profile", "smoke", "--backend", "sb3", "--outputs", str(tmp_path)])
    msg = str(exc.value.code)
    assert msg.startswith(f"shrink-target: no runs of profile 'smoke' (backend sb3) under {tmp_path}/runs/smoke/sb3")
    assert "does not exist" in msg and "python -m armrepro -m profile=smoke backend=sb3" in msg
    assert "not started" not in msg  # not one line per run of the grid


# --- runs by name -------------------------------------------------------------------------------
def _trained_dir(outputs: Path, *overrides: str) -> Path:
    """Make the directory training would put this run in (``run_dir_of`` of its config), with a model file."""
    profile = next(o.split("=", 1)[1] for o in overrides if o.startswith("profile="))
    d = run_dir_of(compose_config([*overrides, f"out_root={outputs / 'runs' / profile}"]))
    d.mkdir(parents=True)
    (d / layout.MODEL_FILE).write_bytes(b"")
    return d


@pytest.fixture()
def outputs(tmp_path: Path) -> Path:
    out = tmp_path / "outputs"
    for ovs in (["algo=td3", "her=true", "strength=1.0", "seed=1"],
                ["algo=td3", "her=true", "strength=0.5", "seed=0"],
                ["algo=ddpg", "her=false", "strength=1.0", "seed=0"],
                ["algo=td3", "her=true", "strength=1.0", "seed=0", "env.target_radius=0.05"]):
        _trained_dir(out, "profile=smoke", "backend=sb3", *ovs)
    _trained_dir(out, "profile=quick", "backend=batched", "algo=td3", "her=true", "strength=1.0", "seed=0")
    return out


def test_fields_find_the_directory_training_chose(outputs: Path) -> None:
    want = outputs / "runs/quick/batched/algo=td3/her=True/strength=1.0/seed=0"  # the documented layout
    for her, strength in (("true", "1"), ("True", "1.0"), ("TRUE", "1.00")):
        assert find_run("quick", "batched", "td3", her, strength, "0", outputs=outputs) == want
    variant = find_run("smoke", "sb3", "td3", "true", "1", "0", ["env.target_radius=0.05"], outputs=outputs)
    assert variant == outputs / "runs/smoke/sb3/env.target_radius=0.05/algo=td3/her=True/strength=1.0/seed=0"


def test_a_user_spelled_path_is_the_real_directory(outputs: Path) -> None:
    real = outputs / "runs/smoke/sb3/algo=td3/her=True/strength=0.5/seed=0"
    assert find_run_path(outputs / "runs/smoke/sb3/algo=td3/her=true/strength=.5/seed=0") == real
    assert find_run_path(real) == real
    # the backend level left out: the given (or default) backend fills it
    assert find_run_path(outputs / "runs/smoke/algo=td3/her=true/strength=0.5/seed=0", "sb3") == real
    assert layout.parse_user_relpath("a/b/algo=td3/her=false/strength=1/seed=2") == layout.RunKey("td3", False, 1.0, 2)
    assert layout.parse_user_relpath("algo=td3/her=maybe/strength=1/seed=2") is None


def test_a_missing_run_names_the_nearest(outputs: Path) -> None:
    with pytest.raises(RunNotFoundError) as exc:
        find_run("smoke", "sb3", "td3", "true", "1", "3", outputs=outputs)  # seed 3 was never trained
    msg = str(exc.value)
    assert msg.startswith(f"{outputs}/runs/smoke/sb3/algo=td3/her=True/strength=1.0/seed=3: no such run directory")
    assert "\n" not in msg  # one line, for the command line's one error line
    listed = msg.split("nearest runs there are: ")[1].split(", ")
    assert listed[0] == f"{outputs}/runs/smoke/sb3/algo=td3/her=True/strength=1.0/seed=1"  # one level differs
    assert len(listed) == 5
    with pytest.raises(RunNotFoundError, match="nearest runs there are:"):
        find_run_path(outputs / "runs/smoke/sb3/algo=td3/her=true/strength=2/seed=0")
    with pytest.raises(RunNotFoundError, match="no runs at all under"):
        find_run("smoke", "sb3", "td3", "true", "1", "0", outputs=outputs.parent / "empty")


def test_bad_fields_are_one_message(outputs: Path) -> None:
    did_you_mean = r"unknown choice 'maybe' for config group 'her' \(choices: false, true\)"
    with pytest.raises(ValueError, match=did_you_mean) as exc:
        find_run("smoke", "sb3", "td3", "maybe", "1", "0", outputs=outputs)
    assert "Config search path" not in str(exc.value)


def test_run_arguments(outputs: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # no params.yaml: --profile is needed, --backend is the config's default
    ap = run_parser("prog", "d", [])
    a = ap.parse_args(["--algo", "td3", "--her", "true", "--strength", "0.5", "--seed", "0", "--profile", "smoke",
                       "--outputs", str(outputs)])
    assert a.backend == "batched"  # as a bare `python -m armrepro`
    a = ap.parse_args(["--algo", "td3", "--her", "true", "--strength", "0.5", "--seed", "0", "--profile", "smoke",
                       "--backend", "sb3", "--outputs", str(outputs)])
    assert run_from_args(a) == outputs / "runs/smoke/sb3/algo=td3/her=True/strength=0.5/seed=0"
    for argv, message in ((["--algo", "td3", "--her", "true", "--profile", "smoke"], "--strength, --seed missing"),
                          (["--algo", "td3", "--her", "true", "--strength", "1", "--seed", "0"], "needs --profile"),
                          ([str(outputs), "--algo", "td3"], "not both"),
                          ([], "name a run")):
        with pytest.raises(ValueError, match=message):
            run_from_args(ap.parse_args(argv))


def test_outputs_mirror_the_run_outside_the_run_tree(outputs: Path, tmp_path: Path) -> None:
    from armrepro.controllers.export import default_onnx_path
    from armrepro.controllers.replay import default_out_dir

    run = outputs / "runs/smoke/sb3/env.target_radius=0.05/algo=td3/her=True/strength=1.0/seed=0"
    rel = run.relative_to(outputs / "runs")
    assert default_out_dir(run) == outputs / "replays" / rel
    assert default_onnx_path(run) == outputs / "exports" / rel / "actor.onnx"
    assert layout.derived_dir(Path("outputs/runs/quick/batched/algo=td3/her=True/strength=1.0/seed=0"), "replays") \
        == Path("outputs/replays/quick/batched/algo=td3/her=True/strength=1.0/seed=0")
    lone = tmp_path / "sb3/algo=td3/her=True/strength=1.0/seed=0"
    with pytest.raises(ValueError, match="--out"):
        default_out_dir(lone)


def test_replay_and_export_cli_errors(outputs: Path, capsys, monkeypatch) -> None:
    from armrepro.controllers.export import main as export_main
    from armrepro.controllers.replay import main as replay_main

    monkeypatch.chdir(REPO)
    fields = ["--algo", "td3", "--her", "true", "--strength", "1", "--seed", "7", "--profile", "smoke",
              "--backend", "sb3", "--outputs", str(outputs)]
    for main in (replay_main, export_main):
        with pytest.raises(SystemExit) as exc:
            main(fields)
        err = capsys.readouterr().err
        assert exc.value.code == 1 and "seed=7: no such run directory" in err and "seed=1" in err
        assert err.count("\n") == 1, err
        assert "Traceback" not in err
    run = outputs / "runs/smoke/sb3/algo=td3/her=True/strength=1.0/seed=1"
    with pytest.raises(SystemExit) as exc:
        replay_main([str(run), "--strength", "0.5"])
    assert exc.value.code == 1 and "--replay-strength" in capsys.readouterr().err
