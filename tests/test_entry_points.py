"""Every entry point that takes training overrides speaks the training CLI: one line, did-you-mean, exit 1."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra.core.global_hydra import GlobalHydra

from armrepro.cli.overrides import override_problem

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ["--algo", "td3", "--her", "true", "--strength", "1", "--seed", "0", "--profile", "smoke"]


@pytest.fixture(autouse=True)
def _no_global_hydra():
    yield
    GlobalHydra.instance().clear()


def _exit(main, argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code), capsys.readouterr().err


def test_the_shared_check_names_the_closest_key_or_choice_or_the_rule() -> None:
    assert override_problem(["profile=smoke", "strength=0.5"]) is None
    assert override_problem(["strenght=0.5"]) == "unknown config key 'strenght'; did you mean 'strength'?"
    assert override_problem(["algo=tdd3"]).startswith("unknown choice 'tdd3' for config group 'algo'; did you mean")
    assert override_problem(["strength=-1"]).startswith("config key 'strength' must be a finite number > 0")
    wrong_type = override_problem(["strength=strong"])
    assert wrong_type is not None and "\n" not in wrong_type and "strength" in wrong_type
    assert override_problem(["strength=strong"], hydra_errors=False) is None  # the training CLI leaves it to Hydra


@pytest.mark.parametrize("module", ["armrepro.controllers.export", "armrepro.controllers.replay"])
def test_export_and_replay_by_fields(module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    main = importlib.import_module(module).main
    monkeypatch.chdir(tmp_path)
    code, err = _exit(main, [*FIELDS, "--override", "env.target_radus=0.05"], capsys)
    assert code == 1 and err.strip().splitlines() == [
        f"python -m {module}: error: unknown config key 'env.target_radus'; did you mean 'env.target_radius'?"]
    code, err = _exit(main, [*FIELDS[:1], "tdd3", *FIELDS[2:]], capsys)
    assert code == 1 and "unknown choice 'tdd3' for config group 'algo'; did you mean 'td3'?" in err
    assert len(err.strip().splitlines()) == 1 and not any(tmp_path.iterdir())


def test_a_stage_override(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    from armrepro.stages.evaluate import main

    monkeypatch.chdir(ROOT)  # params.yaml: the stage's other options
    code, err = _exit(main, ["--profile", "smoke", "--override", "strenght=0.5"], capsys)
    assert code == 1 and err.strip().splitlines() == [
        "python -m armrepro.stages.evaluate: error: unknown config key 'strenght'; did you mean 'strength'?"]


def test_probes_readings(capsys: pytest.CaptureFixture[str]) -> None:
    from armrepro.analysis.probes import main

    code, err = _exit(main, ["--readings", "joint-dampng"], capsys)
    assert code == 1 and err.strip().splitlines() == [
        "python -m armrepro.analysis.probes: error: unknown choice 'joint-dampng' for config group 'reading'; did you mean "
        "'joint-damping'? (choices: " + err.split("(choices: ", 1)[1].strip()]
    assert "Traceback" not in err


def test_a_stage_grid_override_is_checked_by_its_keys_not_composed() -> None:
    """The sensitivity stage hands evaluate `--override seed=range(0,n)`: a sweep, valid; its keys are still checked."""
    from armrepro.cli.overrides import has_sweep, override_problem

    assert has_sweep(["seed=range(0,2)"]) and has_sweep(["strength=0.5,1.0"]) and not has_sweep(["seed=1"])
    assert override_problem(["profile=smoke", "seed=range(0,2)", "strength=0.5,1.0"]) is None
    assert "did you mean 'strength'" in (override_problem(["profile=smoke", "seed=range(0,2)", "strenght=1"]) or "")
    assert "must be a finite number in (0, 2]" in (override_problem(["profile=smoke", "strength=5"]) or "")


def test_the_arm_command(capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m armrepro.arm strenght=0.5``: the closest key on one line, exit 1, nothing printed on stdout."""
    from armrepro.arm.__main__ import main

    code, err = _exit(main, ["strenght=0.5"], capsys)
    assert code == 1 and err.strip().splitlines() == [
        "python -m armrepro.arm: error: unknown config key 'strenght'; did you mean 'strength'?"]
    code, err = _exit(main, ["arm=defualt"], capsys)
    assert code == 1 and "unknown choice 'defualt' for config group 'arm'; did you mean 'default'?" in err
    code, err = _exit(main, ["strength=0.5,1.0"], capsys)  # a sweep: one arm is printed, not a grid
    assert code == 1 and len(err.strip().splitlines()) == 1 and "strength=0.5,1.0" in err
    code, err = _exit(main, ["--strenght", "0.5"], capsys)  # its own flags: the training CLI's parser
    assert code == 1 and err.strip().splitlines() == [
        "python -m armrepro.arm: error: unknown option '--strenght' (--help lists them)"]
    assert capsys.readouterr().out == ""


def test_the_arm_command_as_a_process() -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "armrepro.arm", "strenght=0.5"], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        "python -m armrepro.arm: error: unknown config key 'strenght'; did you mean 'strength'?"]
