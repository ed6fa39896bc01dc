"""Helpers shared by the test modules (plain functions and constants; fixtures are in conftest.py).

Imported as ``from helpers import ...`` (pytest puts ``tests/`` on ``sys.path``). Some of these
were in ``src/armrepro`` although only tests used them; they live here now.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch as th
import yaml

from armrepro.arm import ArmParams, endpoint, mass_matrix
from armrepro.arm.params import MUSCLE_NAMES
from armrepro.batched.nets import OBS_KEYS, StackedPolicy, _pairs
from armrepro.config import Config, compose_config, env_kwargs
from armrepro.logs import ReachLogWriter, read_reach_log
from armrepro.publish import tables
from armrepro.report.document import write_report
from armrepro.report.inputs import load, under
from armrepro.runs import layout, load_controller
from armrepro.runs.driver import train_run
from armrepro.runs.evaluation import run_reaches
from armrepro.runs.identity import run_dir_of
from armrepro.runs.schedule import eval_seed
from armrepro.task import ArmReachEnv

#: learning-curve columns that are measurements of the machine, not results
COST_COLUMNS = ["wall_s", "cpu_s"]


# --- smoke-profile runs ------------------------------------------------------------------------
def smoke(*overrides: str) -> Config:
    """The smoke profile's config with ``overrides`` (sb3 backend unless overridden)."""
    return compose_config(["profile=smoke", "backend=sb3", *overrides])


def train_smoke_run(root: Path, *overrides: str) -> Path:
    """Train one smoke-profile run under ``root`` (sb3 backend unless overridden); its run directory."""
    cfg = smoke(f"out_root={root}", *overrides)
    train_run(cfg)
    return run_dir_of(cfg)


def crash_after_checkpoint(cfg: Config, step: int = 200) -> None:
    """Train ``cfg`` until its checkpoint at ``step`` is written, then crash there (KeyboardInterrupt, caught)."""
    from armrepro.runs import driver

    original = driver._save_checkpoints

    def crash(backend: Any, *args: Any, **kw: Any) -> None:
        original(backend, *args, **kw)
        if backend.num_timesteps == step:
            raise KeyboardInterrupt(f"simulated crash after the checkpoint at step {step}")

    with pytest.MonkeyPatch.context() as mp, pytest.raises(KeyboardInterrupt):
        mp.setattr(driver, "_save_checkpoints", crash)
        train_run(cfg)


def policy_files(run: Path) -> dict[str, bytes]:
    """The network weight files (``*.pth``) inside a run's model.zip, by name."""
    with zipfile.ZipFile(run / layout.MODEL_FILE) as z:
        return {n: z.read(n) for n in z.namelist() if n.endswith(".pth")}


def curve_without_timing(run: Path) -> pd.DataFrame:
    """A run's learning curve without the wall / CPU time columns (which differ between reruns)."""
    return pd.read_csv(run / layout.CURVE_FILE).drop(columns=COST_COLUMNS)


def replay_final_eval(run: Path, cfg: Config) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(reaches of the saved controller rerun on the final evaluation's seed, reaches logged in the run).

    The run's ``final_eval.mcap`` was written by the training process; rerunning the controller
    loaded from ``model.zip`` must give the same reaches.
    """
    controller = load_controller(run)
    rerun = run_reaches(lambda o: controller.predict(o, deterministic=True)[0], ArmReachEnv(**env_kwargs(cfg)),
                        cfg.profile.n_eval_reaches, eval_seed(cfg.seed))
    return rerun, read_reach_log(run / layout.EVAL_LOG_FILE).reaches


# --- moved from src/armrepro (only tests used them) ---------------------------------------------
def flatten_obs(obs: dict[str, np.ndarray]) -> np.ndarray:
    """Dict goal observation(s) (..., n) -> flat float32 (..., 8) in CombinedExtractor order."""
    return np.concatenate([np.asarray(obs[k], dtype=np.float32) for k in OBS_KEYS], axis=-1)


def unflatten_obs(flat: np.ndarray) -> dict[str, np.ndarray]:
    """Flat observation(s) (..., 8) -> the goal-env Dict."""
    return {"achieved_goal": flat[..., 0:2], "desired_goal": flat[..., 2:4], "observation": flat[..., 4:8]}


def from_sb3(policy: StackedPolicy, k: int, sb3_model: Any) -> StackedPolicy:
    """Copy ``sb3_model``'s actor, critic and targets into seed ``k`` of ``policy`` (in place)."""
    with th.no_grad():
        for ours, theirs in _pairs(policy, sb3_model):
            ours.weight[k].copy_(theirs.weight)
            ours.bias[k, 0].copy_(theirs.bias)
    return policy


def glorot_bound(layer: th.nn.Linear) -> float:
    """Half-width of the glorot-uniform range of ``layer``: sqrt(6 / (fan_in + fan_out))."""
    return math.sqrt(6.0 / (layer.in_features + layer.out_features))


def kinetic_energy(p: ArmParams, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Kinetic energy 0.5 dq^T M dq, shape (...) [J]."""
    m = mass_matrix(p, np.asarray(q)[..., 1])
    dq = np.asarray(dq, dtype=np.float64)
    return 0.5 * np.einsum("...i,...ij,...j->...", dq, m, dq)


def jacobian(p: ArmParams, q: np.ndarray) -> np.ndarray:
    """Endpoint Jacobian dp/dq, q (..., 2) [rad] -> (..., 2, 2) [m/rad]; hand velocity = J dq."""
    q = np.asarray(q, dtype=np.float64)
    q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
    l1, l2 = p.upper_arm_length, p.endpoint_from_elbow
    s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
    row_x = np.stack([-l1 * s1 - l2 * s12, -l2 * s12], axis=-1)
    row_y = np.stack([l1 * c1 + l2 * c12, l2 * c12], axis=-1)
    return np.stack([row_x, row_y], axis=-2)


def build(outputs: str | Path) -> Path:
    """Load the tables under ``outputs`` and write the report there; returns the report path."""
    return write_report(load(outputs))


ARM = ArmParams()
DT = 0.02
CONDS = {"DDPG": ("ddpg", False), "DDPG-HER": ("ddpg", True), "TD3": ("td3", False), "TD3-HER": ("td3", True)}
N_SEEDS = 5
RADII = (0.075, 0.05, 0.025, 0.0125, 0.00625)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# --- synthetic stage outputs for the report -----------------------------------------------------------------------
def write_eval_log(path: Path, success_rate: float, seed: int, n_reaches: int = 3, n_steps: int = 50) -> None:
    """A tiny evaluation log: straight-line joint moves towards each target."""
    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    with ReachLogWriter(path, transforms=False) as w:
        q = np.radians([45.0, 60.0])
        for r in range(n_reaches):
            tq = np.radians(rng.uniform(20, 90, 2))
            txy = endpoint(ARM, tq)
            ok = r < round(success_rate * n_reaches)
            goal = tq if ok else q + 0.05
            q0 = q.copy()
            for s in range(n_steps + 1):
                qs = q0 + (goal - q0) * min(1.0, s / (0.6 * n_steps))
                hand = endpoint(ARM, qs)
                w.add_step(reach=r, step=s, t=s * DT, q=qs, dq=np.zeros(2), excitation=rng.uniform(size=6),
                           activation=rng.uniform(size=6), hand=hand, target_q=tq, target_xy=txy,
                           radius=0.075, in_target=bool(np.linalg.norm(hand - txy) < 0.075))
            w.end_reach(reach=r, success=ok, time_to_target=0.3 if ok else None, start_q=q0, target_q=tq,
                        target_xy=txy, radius=0.075, n_steps=n_steps)
            q = goal


def make_outputs(root: Path, *, partial: bool = False, coact: bool = True, logs: int = 4,
                 drop_condition: str | None = None) -> Path:
    """Write every table the report reads (plus meta.json and a few MCAP logs) under ``root``."""
    rng = np.random.default_rng(0)
    runs, curves, shrink = [], [], []
    steps = list(range(0, 100_000, 15_000)) + [100_000]
    n_logged = 0
    for cond, (algo, her) in CONDS.items():
        if cond == drop_condition:
            continue
        for strength in (1.0, 0.5):
            for seed in range(N_SEEDS):
                key = {"algo": algo, "her": her, "strength": strength, "seed": seed, "condition": cond}
                final = float(np.clip((0.97 if her else 0.1) + rng.normal(0, 0.05), 0, 1))
                if seed == 0:
                    final = 0.0 if not her else 1.0
                if cond == "TD3" and seed == 1:
                    final = 0.52
                final = round(final * 20) / 20
                mcap = f"eval/logs/algo={algo}/her={her}/strength={strength}/seed={seed}.mcap"
                if n_logged < logs and seed in (0, 1) and strength == 1.0:
                    write_eval_log(root / mcap, final, seed)
                    n_logged += 1
                ttt = 0.3 + rng.normal(0, 0.03) if final > 0 else math.nan
                runs.append({**key, "n_reaches": 20, "fraction_success": final, "ttt_median": ttt,
                             "ttt_q25": ttt - 0.05, "ttt_q75": ttt + 0.05, "mean_return": -3.0,
                             "trained": final > 0, "train_steps": 100_000,
                             "train_wall_s": 300 + 10 * seed, "train_cpu_s": 280 + 10 * seed,
                             "train_peak_rss_mb": 450 + seed, "mcap": mcap})
                for st in steps:
                    m = st * DT / 60
                    f = final * (1 - math.exp(-m / (6 if her else 30)))
                    f = round(f * 20) / 20
                    t = 0.1 + 0.2 * m / 33 if f > 0 else math.nan
                    curves.append({**key, "step": st, "sim_minutes": m, "n_reaches": 20,
                                   "fraction_success": f, "ttt_median": t, "ttt_q25": t, "ttt_q75": t,
                                   "mean_return": -3.0,
                                   "wall_s": st / 300, "cpu_s": st / 320})
                for rad in RADII:
                    f = final * min(1.0, (rad / 0.05) ** 1.5)
                    shrink.append({**key, "radius": rad, "n_reaches": 20, "fraction_success": f,
                                   "ttt_median": 0.35 if f > 0 else math.nan, "ttt_q25": 0.3, "ttt_q75": 0.4})
    hist, ext, nact = [], [], []
    if coact:
        for cond in ("DDPG-HER", "TD3-HER"):
            algo, her = CONDS[cond]
            for strength in (1.0, 0.5):
                g = {"algo": algo, "her": her, "strength": strength, "condition": cond}
                for m in MUSCLE_NAMES:
                    counts = np.r_[50, np.full(18, 2), 40]
                    for b, c in enumerate(counts):
                        hist.append({**g, "muscle": m, "bin_lo": b * 0.05, "bin_hi": (b + 1) * 0.05,
                                     "count": int(c), "fraction": c / counts.sum()})
                for m in [*MUSCLE_NAMES, "all"]:
                    ext.append({**g, "muscle": m, "n_commands": 1000, "frac_below": 0.5, "frac_above": 0.32,
                                "frac_extreme": 0.82})
                for n, c in enumerate([2, 3, 7, 50, 25, 10, 3]):
                    nact.append({**g, "n_active": n, "count": c, "fraction": c / 100})
    missing = ["algo=td3/her=True/strength=0.5/seed=9: no done.json"] if partial else []
    write = {
        tables.EVAL_RUNS: pd.DataFrame(runs, columns=tables.EVAL_RUN_COLUMNS),
        tables.EVAL_CURVES: pd.DataFrame(curves, columns=tables.EVAL_CURVE_COLUMNS),
        tables.SHRINK_RUNS: pd.DataFrame(shrink, columns=tables.SHRINK_RUN_COLUMNS),
        tables.COACT_HIST: pd.DataFrame(hist, columns=tables.COACT_HIST_COLUMNS),
        tables.COACT_EXTREMES: pd.DataFrame(ext, columns=tables.COACT_EXTREME_COLUMNS),
        tables.COACT_NACTIVE: pd.DataFrame(nact, columns=tables.COACT_NACTIVE_COLUMNS),
    }
    for path, df in write.items():
        p = under(path, root)
        p.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(p, index=False, float_format="%.10g")
    meta = {
        tables.EVAL_META: {"profile": "paper", "n_seeds": N_SEEDS, "n_reaches": 20,
                           "expected_runs": len(runs) + len(missing), "finished_runs": len(runs),
                           "missing_runs": missing, "partial": partial, "git_commit": "abc1234",
                           "code_fingerprint": "f00dfeedf00dfeed",
                           "versions": {"numpy": np.__version__, "python": "3.11"}, "stage_wall_s": 12.5},
        tables.SHRINK_META: {"profile": "paper", "missing_runs": missing, "partial": partial,
                             "stage_wall_s": 3.0},
        tables.COACT_META: {"min_success": 0.9, "active_threshold": 0.1, "n_runs": 12, "stage_wall_s": 1.0},
    }
    for path, m in meta.items():
        under(path, root).write_text(json.dumps(m))
    return root


# --- reading the report ------------------------------------------------------------------------
def section(text: str, heading: str) -> str:
    start = text.index(heading)
    nxt = text.find("\n## ", start + 1)
    return text[start:nxt if nxt > 0 else None]


def figure_links(text: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)


# --- copies of the project ---------------------------------------------------------------------
REPO = Path(__file__).resolve().parents[1]


def committed_params() -> dict[str, Any]:
    """The project's params.yaml as committed (HEAD), not as ``dvc exp run -S`` may have edited it in place;
    the working file when there is no commit to read (a source tree outside git)."""
    shown = subprocess.run(["git", "show", "HEAD:params.yaml"], cwd=REPO, capture_output=True, text=True)
    return yaml.safe_load(shown.stdout if shown.returncode == 0 else (REPO / "params.yaml").read_text())


def copy_project(dst: Path, params: dict[str, Any]) -> Path:
    """A copy of the tracked (and new, not ignored) files in ``dst``, ``params`` merged into its
    ``params.yaml`` as committed (one level deep; a working copy edited for a study does not leak into the
    tests), committed as its own git repository; returns ``dst``."""
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if (REPO / f).is_file() and not f.startswith("outputs/"):
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / f, dst / f)
    (dst / "dvc.lock").unlink(missing_ok=True)
    merged = committed_params()
    for k, v in params.items():
        if isinstance(v, dict):
            merged[k].update(v)
        else:
            merged[k] = v
    (dst / "params.yaml").write_text(yaml.safe_dump(merged, sort_keys=False))
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "copy"]):
        subprocess.run(cmd, cwd=dst, check=True, capture_output=True)
    return dst



# --- study plans ---------------------------------------------------------------------------------------------
def write_study_plan(outputs: str | Path, profile: str, backend: str, *overrides: str) -> Path:
    """Write the plan of the study of ``overrides`` under the outputs root ``outputs`` (what its sweep writes
    before it trains, ``python -m armrepro --write-plan``), for runs a test trained by the driver; its path."""
    from armrepro.stages.common import grid_overrides
    from armrepro.study.expand import build_plan
    from armrepro.study.store import write_plan

    return write_plan(build_plan(profile, grid_overrides(outputs, profile, backend, list(overrides))))
