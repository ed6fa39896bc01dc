"""Sweeps, readings and repeated keys refused before anything is written (issue 37, items 1, 2 and 4).

Each case runs ``python -m armrepro``'s own function (``armrepro.__main__.cli``) in this process, in
an empty working directory with ``out_root`` inside it, and must end with exit status 1, one
``error:`` line naming what is wrong, no traceback, and no file or directory (no ``multirun.yaml``).
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import pytest

from armrepro.__main__ import cli, precheck
from armrepro.config import ConfigError, compose_config
from armrepro.runs.identity import config_hash
from armrepro.validation.readings import check_selection, reading_settings
from armrepro.validation.sweep import MAX_SWEEP_RUNS, check_sweep

#: (overrides on top of profile=smoke, words the one line must contain)
REFUSED: list[tuple[str, tuple[str, ...]]] = [
    # sweeps: too large (before anything is listed), or of no run
    ("-m profile.n_seeds=100000000 algo=td3 her=true strength=1.0", ("'profile.n_seeds'", "[1, 256]")),
    ("-m profile.n_seeds=4294967296", ("'profile.n_seeds'", "[1, 256]")),
    ("-m profile.n_seeds=0", ("'profile.n_seeds'", "got 0")),
    ("-m profile.n_seeds=-3", ("'profile.n_seeds'", "got -3")),
    ("-m seed=range(0,-5)", ("no run", "seed=range(0,-5)")),
    ("-m seed=range(3,3)", ("no run", "seed=range(3,3)")),
    ("-m seed=range(0,100000000)", ("800000000 runs", f"{MAX_SWEEP_RUNS}", "seed 100000000")),
    ("-m profile.n_seeds=2,300", ("'profile.n_seeds'", "got 300")),
    ("-m strength=0.5,5", ("'strength'", "(0, 2]", "got 5")),
    ("-m strength=range(1,10)", ("'strength'", "(0, 2]", "got 3")),
    ("-m algo.learning_rate=0.001,1e30", ("'algo.learning_rate'", "(0, 1]")),
    ("-m env.step_reward=nan,-inf", ("'env.step_reward'",)),
    # single runs: a huge n_seeds is refused before a batch of that many seeds is composed
    ("backend=batched profile.n_seeds=100000000", ("'profile.n_seeds'", "[1, 256]")),
    # readings
    ("reading=[clamp-stops,soft-joint-limits]", ("'clamp-stops'", "'soft-joint-limits'", "'arm.joint_stops'")),
    ("reading=[activation-15-50,activation-50-66]", ("'activation-15-50'", "'activation-50-66'", "'arm.t_act'")),
    ("-m reading=[clamp-stops,soft-joint-limits]", ("'clamp-stops'", "'soft-joint-limits'", "'arm.joint_stops'")),
    ("-m reading=[joint-damping],[clamp-stops,soft-joint-limits]", ("'arm.joint_stops'",)),
    ("reading=[baseline,baseline]", ("'baseline'", "twice")),
    ("reading=[joint-damping,joint-damping]", ("'joint-damping'", "twice")),
    ("reading=[baseline,joint-damping]", ("'baseline'", "reading=[joint-damping]")),
    ("reading=clamp-stops arm.joint_stops=soft", ("'arm.joint_stops'", "'clamp-stops'", "'soft'")),
    ("-m reading=[joint-damping] arm.joint_damping=1.0,2.0", ("'arm.joint_damping'", "2.0", "'joint-damping'")),
    # a key given twice
    ("seed=0 seed=1", ("'seed'", "twice", "seed=0", "seed=1")),
    ("-m seed=0 seed=1", ("'seed'", "twice")),
    ("strength=0.5 strength=0.5", ("'strength'", "twice")),
    ("algo=td3 algo=ddpg", ("'algo'", "twice")),
    ("reading=[joint-damping] reading=[clamp-stops]", ("'reading'", "twice")),
]


@pytest.fixture(autouse=True)
def _hydra_state(hydra_state: None) -> None:
    """Every test here: the shared ``hydra_state`` fixture (conftest.py)."""


@pytest.mark.timeout(120)
@pytest.mark.parametrize("overrides, words", REFUSED, ids=[ov for ov, _ in REFUSED])
def test_refused_with_one_line_and_nothing_written(overrides: str, words: tuple[str, ...], tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    args = overrides.split()
    flags = [a for a in args if a == "-m"]
    t0 = time.perf_counter()
    with pytest.raises(SystemExit) as exit_:
        cli([*flags, "profile=smoke", f"out_root={tmp_path / 'runs'}", *[a for a in args if a != "-m"]])
    seconds = time.perf_counter() - t0
    err = capsys.readouterr().err
    assert exit_.value.code == 1, err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)
    assert sorted(p.name for p in tmp_path.rglob("*")) == []
    assert seconds < 30, f"{seconds:.1f} s to refuse {overrides}"


def test_a_huge_sweep_is_counted_without_listing_it() -> None:
    """The sweep's size is arithmetic: a 10^12-run sweep is refused with kilobytes, not gigabytes."""
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=r"has 8000000000000 runs"):
            check_sweep(["profile=smoke", "seed=range(0,1000000000000)"])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 50e6, f"peak {peak / 1e6:.0f} MB"


@pytest.mark.parametrize("overrides, runs", [
    (["profile=smoke"], 16), (["profile=paper"], 256), (["profile=smoke", "algo=td3", "seed=0"], 4),
    (["profile=smoke", "profile.n_seeds=5"], 40), (["profile=smoke", "seed=range(0,10,3)"], 32),
    (["profile=smoke", "env.target_radius=0.05,0.025"], 32), (["profile=paper,smoke"], 512),
    (["profile=smoke", "reading=baseline,joint-damping"], 32),
])
def test_the_count_is_the_grids(overrides: list[str], runs: int) -> None:
    """Counted as Hydra's sweeper expands it (a swept profile counts its largest seed axis)."""
    assert check_sweep(overrides) == runs


@pytest.mark.parametrize("args", [
    ["-m", "profile=smoke"], ["-m", "profile=paper"], ["-m", "profile=smoke", "reading=[joint-damping,reward-entry]"],
    ["-m", "profile=smoke", "seed=range(0,2)", "strength=0.5,1.0"], ["profile=smoke", "reading=[]"],
    ["profile=smoke", "reading=[activation-50-66,reward-entry]"], ["profile=smoke", "strength=2.0"],
    ["profile=smoke", "reading=clamp-stops", "arm.joint_stops=clamp"],  # the reading's own value agrees
    ["-m", "profile=smoke", "reading=glob(*)"], ["-m", "profile=smoke", "reading=[clamp-stops],[soft-joint-limits]"],
    ["-m", "profile=smoke", "strength=range(0.25,2.0,0.25)"],
])
def test_valid_commands_pass(args: list[str]) -> None:
    assert precheck(args) is None


def test_an_empty_reading_list_is_the_baseline() -> None:
    """``reading=[]`` is conf/config.yaml's default: the runs of reading=baseline (same config hash)."""
    assert config_hash(compose_config(["profile=smoke", "reading=[]"])) == \
        config_hash(compose_config(["profile=smoke", "reading=baseline"])) == \
        config_hash(compose_config(["profile=smoke"]))


def test_every_reading_declares_keys_and_agreeing_readings_combine() -> None:
    from armrepro.stages.defaults import group_names

    names = [n for n in group_names("reading") if n != "baseline"]
    assert len(names) >= 12 and reading_settings("baseline") == {}
    for n in names:
        assert reading_settings(n), n  # every reading but the baseline sets something
    assert reading_settings("clamp-stops") == {"arm.joint_stops": "clamp"}
    check_selection(["joint-damping", "reward-entry", "activation-50-66"])  # disjoint keys: combined
    with pytest.raises(ConfigError, match="'reward-entry' and 'reward-replace'.*'env.reward_mode'"):
        check_selection(["reward-entry", "reward-replace"])


@pytest.mark.parametrize("stage, argv", [
    ("evaluate", ["--reading", "clamp-stops", "--reading", "soft-joint-limits"]),
    ("sensitivity", ["--readings", "clamp-stops+soft-joint-limits"]),
    ("sensitivity", ["--combination", "activation-15-50", "activation-50-66"]),
])
def test_stages_refuse_conflicting_readings(stage: str, argv: list[str], capsys: pytest.CaptureFixture[str],
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    monkeypatch.chdir(Path(__file__).resolve().parents[1])  # params.yaml: the stage's defaults
    with pytest.raises(SystemExit) as exc:
        importlib.import_module(f"armrepro.stages.{stage}").main(["--profile", "smoke", *argv])
    err = capsys.readouterr().err
    assert exc.value.code == 1 and "conflict" in err and "Traceback" not in err, err
    assert err.count("\n") == 1 and err.startswith(f"python -m armrepro.stages.{stage}: error: readings '"), err


@pytest.mark.slow
@pytest.mark.timeout(300)
@pytest.mark.parametrize("args", [
    ["profile.n_seeds=100000000", "algo=td3", "her=true", "strength=1.0"], ["profile.n_seeds=0"],
    ["profile.n_seeds=-3"],
    ["seed=range(0,-5)"],
], ids=["n_seeds 1e8", "n_seeds 0", "n_seeds -3", "empty range"])
def test_the_issues_sweeps_through_python_m(args: list[str], tmp_path: Path) -> None:
    """The issue's commands as typed, under a 4 GiB address-space limit: exit 1 within seconds, one line, nothing
    written (before: 4.9 GB after 39 s, or "0/0 runs done", exit 0 and multirun.yaml)."""
    import resource
    import subprocess
    import sys

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "armrepro", "-m", "profile=smoke", *args, "out_root=scratch"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120, preexec_fn=limit, check=False)
    assert res.returncode == 1, res.stderr[-2000:]
    assert res.stderr.startswith("error: ") and res.stderr.count("\n") == 1, res.stderr[-2000:]
    assert time.perf_counter() - t0 < 60
    assert list(tmp_path.iterdir()) == []


REPO = Path(__file__).resolve().parents[1]
RUN = ["--algo", "td3", "--her", "true", "--strength", "1", "--seed", "0", "--profile", "smoke"]
#: (module, arguments, words the one line must contain): the other entry points speak the training CLI's way
ENTRY_REFUSALS: list[tuple[str, list[str], tuple[str, ...]]] = [
    ("armrepro.analysis.probes", ["--strenght", "1"], ("unknown option '--strenght'", "did you mean '--strength'?")),
    ("armrepro.analysis.probes", ["strenght=0.5"], ("'strenght=0.5'", "did you mean '--strength 0.5'?")),
    ("armrepro.analysis.probes", ["--readings", "clampstops"], ("'clampstops'", "did you mean 'clamp-stops'?")),
    ("armrepro.analysis.probes", ["--n-sub", "0"], ("n_sub",)),
    ("armrepro.controllers.export", ["--outptus", "x"], ("did you mean '--outputs'?",)),
    ("armrepro.controllers.export", ["--backend", "batchd", *RUN], ("invalid choice: 'batchd'", "did you mean 'batched'?")),
    ("armrepro.controllers.export", ["--algo", "tdd3", *RUN[2:]], ("'tdd3'", "did you mean 'td3'?")),
    ("armrepro.controllers.export", [*RUN, "--override", "strenght=1"], ("'strenght'", "did you mean 'strength'?")),
    ("armrepro.controllers.export", ["strength=1"], ("strength=1: no such run directory", "--strength 1")),
    ("armrepro.controllers.export", RUN, ("seed=0: no such run directory", "no runs at all")),
    ("armrepro.controllers.export", [], ("name a run",)),
    ("armrepro.controllers.replay", [*RUN, "--reaches", "0"], ("--reaches must be at least 1",)),
    ("armrepro.controllers.replay", [*RUN, "--profile", "smokee"], ("'smokee' is not a profile", "did you mean 'smoke'?")),
    ("armrepro.controllers.replay", ["no/such/run"], ("no/such/run: no such run directory",)),
    ("armrepro.stages.evaluate", ["--profile", "smokee"], ("'smokee' is not a profile", "did you mean 'smoke'?")),
    ("armrepro.stages.evaluate", ["--profile", "smoke", "strenght=0.5"], ("--override strenght=0.5",)),
    ("armrepro.stages.evaluate", ["--profile", "smoke", "--override", "strenght=0.5"], ("did you mean 'strength'?",)),
    ("armrepro.stages.evaluate", ["--profile", "smoke", "--allow-partail"], ("did you mean '--allow-partial'?",)),
    ("armrepro.stages.evaluate", ["--profile", "smoke", "--backend", "gpu"], ("invalid choice: 'gpu'",)),
    ("armrepro.stages.report", ["--profile", "smoke", "--dpi", "5"], ("--dpi must be at least 20",)),
    ("armrepro.stages.sensitivity", ["--profile", "smoke", "--readings", "clampstops"], ("'clampstops'",)),
]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("module, argv, words", ENTRY_REFUSALS, ids=[f"{m} {' '.join(a)}" for m, a, _ in ENTRY_REFUSALS])
def test_every_entry_point_refuses_with_one_line(module: str, argv: list[str], words: tuple[str, ...], tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """probes, export, replay and the stages: exit 1, one ``<prog>: error:`` line (the closest valid name when one
    is close), no usage block, no traceback, nothing written (the stages read the repository's params.yaml)."""
    import importlib

    monkeypatch.chdir(tmp_path)
    extra = ["--params", str(REPO / "params.yaml")] if ".stages." in module else []
    where = "--root" if module.endswith(".sensitivity") else "--outputs"
    extra += [where, str(tmp_path / "outputs")] if module != "armrepro.analysis.probes" and "--outptus" not in argv else []
    with pytest.raises(SystemExit) as exit_:
        importlib.import_module(module).main([*argv, *extra])
    err = capsys.readouterr().err
    assert exit_.value.code == 1, err
    assert err.startswith(f"python -m {module}: error: ") and err.count("\n") == 1, err
    assert "usage:" not in err and "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert sorted(p.name for p in tmp_path.rglob("*")) == []


def test_the_issues_stage_outputs_path_through_python_m(tmp_path: Path) -> None:
    """`python -m armrepro.stages.evaluate --profile smoke --backend batched --outputs "o/ünï"`: the stage's own
    message on one line (its runs are missing), exit 1, not a Hydra parse traceback; nothing written."""
    import subprocess
    import sys

    for name in ("ünï", "a,b", "a=b", "it's"):
        res = subprocess.run([sys.executable, "-m", "armrepro.stages.evaluate", "--params", str(REPO / "params.yaml"),
                              "--profile", "smoke", "--backend", "batched", "--outputs", f"o/{name}"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False)
        assert res.returncode == 1, res.stderr[-2000:]
        assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr[-2000:]
        assert res.stderr.startswith(f"evaluate: no runs of profile 'smoke' (backend batched) under o/{name}/runs")
    assert list(tmp_path.iterdir()) == []
