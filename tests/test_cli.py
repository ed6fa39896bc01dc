"""The training command line `python -m armrepro`: --help, did-you-mean errors, batched seeds, run lines, gym."""

from __future__ import annotations

import importlib.resources
import io
import subprocess
import sys
from contextlib import redirect_stderr
from pathlib import Path

import pytest
from hydra.core.global_hydra import GlobalHydra

from armrepro.__main__ import precheck
from armrepro.config import BACKEND_HELP, Backend, ConfigError, compose_config, launcher_choices

ROOT = Path(__file__).resolve().parents[1]
#: a tiny sb3 run: 200 steps, evaluations at 0, 100 and 200 (ddpg without HER: the fastest)
TINY = ["profile=smoke", "backend=sb3", "profile.total_timesteps=200", "profile.eval_every=100"]


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "armrepro", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, check=False)


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture(autouse=True)
def _no_global_hydra():
    yield
    GlobalHydra.instance().clear()


# --- --help ----------------------------------------------------------------------------------
def _group_choices(group: str) -> list[str]:
    folder = importlib.resources.files("armrepro.conf").joinpath(*group.split("/"))
    return sorted(f.name.removesuffix(".yaml") for f in folder.iterdir() if f.name.endswith(".yaml"))


def test_help_lists_the_groups_their_choices_and_examples(tmp_path: Path) -> None:
    res = _run(["--help"], tmp_path)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "powered by Hydra" not in out.splitlines()[0]
    for group in ("algo", "her", "profile", "arm"):
        assert f"{group}: {', '.join(_group_choices(group))}" in out, group
    assert _group_choices("algo") == ["ddpg", "sac", "td3"] and _group_choices("profile") == ["paper", "quick", "smoke"]
    launchers = _group_choices("hydra/launcher")
    assert set(launchers) >= {"local", "slurm", "submitit_local"}
    assert all(name in out.split("hydra/launcher (with -m):", 1)[1].splitlines()[0] for name in launchers)
    for b in Backend:
        assert f"{b.value}  " in out and BACKEND_HELP[b] in out, b
    assert "== Examples ==" in out and "-m hydra/launcher=slurm" in out and "profile=paper" in out
    assert "Runs are written to outputs/runs/quick/<backend>" in out  # the default profile's root
    assert _files(tmp_path) == []
    # --hydra-help stays Hydra's own
    hydra_help = _run(["--hydra-help"], tmp_path)
    assert hydra_help.returncode == 0 and hydra_help.stdout.startswith("Hydra (1.")


def test_help_choices_follow_the_code() -> None:
    assert set(BACKEND_HELP) == set(Backend)
    assert launcher_choices().split(", ") == [n + (" (default)" if n == "local" else "")
                                              for n in _group_choices("hydra/launcher")]


# --- did you mean ----------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["strenght=0.5"], "unknown config key 'strenght'; did you mean 'strength'?"),
    (["+strenght=0.5"], "unknown config key 'strenght'; did you mean 'strength'?"),
    (["++strenght=0.5"], "unknown config key 'strenght'; did you mean 'strength'?"),
    (["env.timout=1"], "unknown config key 'env.timout'; did you mean 'env.timeout'?"),
    (["+arm.strength=0.5"], "unknown config key 'arm.strength'; did you mean 'strength'?"),
    (["algo=tdd3"], "unknown choice 'tdd3' for config group 'algo'; did you mean 'td3'? (choices: ddpg, sac, td3)"),
    (["her=maybe"], "unknown choice 'maybe' for config group 'her' (choices: false, true)"),
    (["profle=paper"], "unknown config key 'profle'; did you mean 'profile'?"),
    (["-m", "strenght=0.5,1.0"], "unknown config key 'strenght'; did you mean 'strength'?"),
    (["-m", "her=true,maybe"], "unknown choice 'maybe' for config group 'her'"),
    (["-m", "hydra/launcher=slrum"], "unknown choice 'slrum' for config group 'hydra/launcher'; did you mean 'slurm'?"),
    (["+seed=3"], "config key 'seed' exists: set it with seed=3"),
    (["-m", "seed=0,-1"], "config key 'seed' must be an integer in [0, 4294967295]"),
    (["-m", "backend=batched", "seed=range(0,3)"], "config key 'seed' must be < profile.n_seeds=2 with backend=batched"),
    (["seed=-1"], "config key 'seed' must be an integer in [0, 4294967295]"),
])
def test_precheck_names_the_closest_valid_key_or_choice(args: list[str], message: str) -> None:
    problem = precheck([*args, "profile=smoke"])
    assert problem is not None and problem.startswith(message), problem


@pytest.mark.parametrize("args", [
    ["profile=smoke", "algo=ddpg", "her=false", "env.target_radius=0.05", "arm.f_max.0=900"],
    ["-m", "algo=td3,ddpg", "her=true,false", "seed=range(0,4)", "hydra/launcher=submitit_local"],
    ["-m", "hydra.launcher.n_jobs=1", "algo=glob(*)"],
    ["--help", "strenght=1"],  # not a run: left to Hydra
])
def test_precheck_passes_valid_commands(args: list[str]) -> None:
    assert precheck(args) is None


def test_unknown_key_ends_with_one_line_exit_1_and_writes_nothing(tmp_path: Path) -> None:
    for args in (["strenght=0.5"], ["+strenght=0.5"], ["-m", "strenght=0.5,1.0"]):
        res = _run([*args, f"out_root={tmp_path / 'runs'}"], tmp_path)
        assert res.returncode == 1, res.stderr
        assert res.stderr.strip().splitlines() == ["error: unknown config key 'strenght'; did you mean 'strength'?"]
        assert _files(tmp_path) == []


def test_a_wrong_type_stays_a_clear_error(tmp_path: Path) -> None:
    res = _run(["strength=strong", f"out_root={tmp_path / 'runs'}"], tmp_path)
    assert res.returncode == 1 and "Traceback" not in res.stderr and "strength" in res.stderr, res.stderr
    assert _files(tmp_path) == []


# --- batched seeds -----------------------------------------------------------------------------
def test_batched_seed_at_or_above_n_seeds_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"config key 'seed' must be < profile.n_seeds=2 with backend=batched"):
        compose_config(["profile=smoke", "backend=batched", "seed=2"])
    assert compose_config(["profile=smoke", "backend=batched", "seed=1"]).seed == 1
    assert compose_config(["profile=smoke", "backend=sb3", "seed=2"]).seed == 2  # sb3: any seed


def test_batched_seed_from_the_cli(tmp_path: Path) -> None:
    common = ["profile=smoke", "backend=batched", f"out_root={tmp_path / 'runs'}"]
    res = _run([*common, "seed=5"], tmp_path)
    assert res.returncode == 1, res.stderr
    line = res.stderr.strip()
    assert len(line.splitlines()) == 1 and line.startswith("error: config key 'seed' must be < profile.n_seeds=2")
    assert "backend=batched" in line and "got 5" in line
    assert _files(tmp_path) == []
    # in a sweep too, before any job starts (no multirun.yaml)
    res = _run(["-m", *common, "algo=td3", "her=true", "strength=1.0", "seed=0,5"], tmp_path)
    assert res.returncode == 1 and res.stderr.startswith("error: config key 'seed' must be < profile.n_seeds=2")
    assert _files(tmp_path) == []
    # 0 < seed < n_seeds in a single run: that seed alone (K = 1), not a silent no-op
    res = _run([*common, "seed=1", "algo=ddpg", "her=false", "profile.total_timesteps=200", "profile.eval_every=100"],
               tmp_path)
    assert res.returncode == 0, res.stderr
    assert "training ddpg her=false strength=1.0 seed=1 (batched, smoke profile)" in res.stderr
    assert [p.parent.name for p in (tmp_path / "runs").rglob("done.json")] == ["seed=1"]


# --- run lines ---------------------------------------------------------------------------------
@pytest.mark.timeout(300)
def test_a_run_prints_its_directory_and_a_summary(tmp_path: Path) -> None:
    args = [*TINY, "algo=ddpg", "her=false", f"out_root={tmp_path / 'runs'}"]
    run_dir = tmp_path / "runs" / "sb3" / "profile.eval_every=100,profile.total_timesteps=200" / \
        "algo=ddpg/her=False/strength=1.0/seed=0"
    res = _run(args, tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("[armrepro]")]
    assert lines[0] == f"[armrepro] training ddpg her=false strength=1.0 seed=0 (sb3, smoke profile) -> {run_dir}"
    assert lines[1].startswith("[armrepro] starting: importing torch and stable-baselines3, ")
    assert lines[1].endswith("arm kernel ...") and "kernel" in lines[1]
    done = lines[-1]
    assert done.startswith("[armrepro] done: ddpg her=false strength=1.0 seed=0, final success ")
    assert done.endswith(f" min -> {run_dir}") and (run_dir / "done.json").is_file()
    # rerun: finished, says so in one line
    again = _run(args, tmp_path)
    assert again.returncode == 0
    skipped = (f"[armrepro] done: ddpg her=false strength=1.0 seed=0, already done (finished earlier with the "
               f"same config and code), skipped -> {run_dir}")
    assert [ln for ln in again.stderr.splitlines() if ln.startswith("[armrepro]")] == [skipped]


@pytest.mark.timeout(300)
def test_batched_condition_prints_one_start_line_and_one_summary_per_seed(tmp_path: Path) -> None:
    from armrepro.runs.driver import condition_configs, train_runs
    from armrepro.runs.identity import run_dir_of

    cfg = compose_config([*TINY, "algo=td3", "her=true", "backend=batched", f"out_root={tmp_path}"])
    cfgs = condition_configs(cfg)
    err = io.StringIO()
    with redirect_stderr(err):
        results = train_runs(cfgs)
    dirs = [run_dir_of(c) for c in cfgs]
    lines = [ln for ln in err.getvalue().splitlines() if ln.startswith("[armrepro]")]
    assert lines[0] == (f"[armrepro] training td3 her=true strength=1.0 seeds 0, 1 (batched, 2 seeds together, "
                        f"smoke profile) -> {dirs[0].parent}/seed=*")
    done = [ln for ln in lines if ln.startswith("[armrepro] done:")]
    assert len(done) == 2
    for line, d, r, seed in zip(done, dirs, results, (0, 1)):
        assert line.startswith(f"[armrepro] done: td3 her=true strength=1.0 seed={seed}, "
                               f"final success {r['fraction_success']:.2f}, ")
        assert line.endswith(f" min (2 seeds batched) -> {d}")


# --- gymnasium registration --------------------------------------------------------------------
def test_import_armrepro_registers_the_env_without_torch(tmp_path: Path) -> None:
    code = ("import sys, gymnasium as gym, armrepro\n"
            "heavy = [m for m in ('torch', 'stable_baselines3', 'numba') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "env = gym.make('armrepro/ArmReach-v0')\n"
            "obs, _ = env.reset(seed=0)\n"
            "obs, reward, terminated, truncated, info = env.step(env.action_space.sample())\n"
            "assert set(obs) >= {'observation', 'achieved_goal', 'desired_goal'}, obs\n"
            "print(type(env.unwrapped).__name__, float(reward))\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("ArmReachEnv ")
    # gymnasium 1.x loads no plugin entry points; its "module:env_id" form imports the package itself
    code = "import gymnasium as gym; env = gym.make('armrepro:armrepro/ArmReach-v0'); env.reset(seed=0)"
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True, timeout=120)
