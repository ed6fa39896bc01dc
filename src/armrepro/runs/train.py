"""One training run by the paper's protocol: train, evaluate periodically, checkpoint, resume.

``train_run(cfg, run_dir)`` trains for ``profile.total_timesteps`` env steps, evaluates the
controller (exploration off) on ``profile.n_eval_reaches`` reaches at step 0, every
``profile.eval_every`` steps and at the end, and writes into ``run_dir``:

* ``config.yaml`` (the resolved config), ``versions.json`` (libraries, git commit), ``train.log``;
* ``learning_curve.csv`` (one row per evaluation: step, simulated minutes, fraction success,
  time to target median / IQR over successful reaches, mean return, wall and CPU seconds);
* ``model.zip`` (the final SB3 model), ``final_eval.mcap`` (every reach of the final evaluation);
* ``done.json`` **last**, with a hash of the config.

A checkpoint (model, replay buffer with its HER state, the training env, every RNG, the curve so
far) is written atomically at every evaluation. Rerunning the same command after a crash, even a
SIGKILL, restarts from the last checkpoint and produces the same result as an uninterrupted run;
a finished run with the same config hash is skipped and writes nothing.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from armrepro.config import Config, env_kwargs
from armrepro.runs import layout
from armrepro.runs.artifacts import (
    complete_checkpoints,
    cpu_seconds,
    peak_rss_mb,
    prune_checkpoints,
    read_done,
    to_yaml,
    write_atomic,
    write_checkpoint,
)
from armrepro.runs.evaluation import run_reaches, summarize

log = logging.getLogger("armrepro.train")
log.propagate = False  # train.log only; the console gets one line per evaluation (or the bar)

#: Config keys that do not change results (excluded from the config hash).
_NON_RESULT_KEYS = ("progress_bar", "out_root")


def config_dict(cfg: Config) -> dict[str, Any]:
    """The config as plain JSON-able data (enums as strings)."""
    return json.loads(json.dumps(asdict(cfg), default=str))


def config_hash(cfg: Config) -> str:
    """Stable hash of every config value that affects the results."""
    d = {k: v for k, v in config_dict(cfg).items() if k not in _NON_RESULT_KEYS}
    if d.get("backend") == "sb3":  # the default backend leaves the hash of SB3 runs as it was
        d.pop("backend")
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def run_key(cfg: Config) -> layout.RunKey:
    """Grid coordinates of the run described by ``cfg``."""
    return layout.RunKey(str(cfg.algo.name), bool(cfg.her.enabled), float(cfg.strength), int(cfg.seed))


def eval_seed(seed: int) -> int:
    """Seed of the evaluation env, independent of the training streams of the same seed."""
    return int(np.random.SeedSequence([seed, 0xE7A1]).generate_state(1)[0])


def library_versions() -> dict[str, str]:
    """Versions of the libraries that determine the numbers, plus the git commit if known."""
    import gymnasium
    import numba
    import stable_baselines3
    import torch

    import armrepro

    v = {
        "python": sys.version.split()[0],
        "armrepro": armrepro.__version__,
        "numpy": np.__version__,
        "numba": numba.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "pandas": pd.__version__,
    }
    try:
        root = Path(__file__).resolve().parents[3]
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5, check=False).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=False).stdout.strip()
        if commit:
            v["git_commit"] = commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return v


def eval_points(total: int, every: int) -> list[int]:
    """Steps at which the controller is evaluated: 0, every ``every`` steps, and ``total``."""
    pts = list(range(0, total, every))
    return pts + [total]










# --- checkpoints ------------------------------------------------------------------------------
def _latest_checkpoint(run_dir: Path, chash: str) -> Path | None:
    """The newest complete checkpoint written with this config, or None."""
    found = complete_checkpoints(run_dir, chash)
    return found[max(found)] if found else None


def _save_checkpoint(run_dir: Path, chash: str, model: Any, state: dict[str, Any]) -> None:
    """Write a checkpoint atomically (see :func:`write_checkpoint`); older ones removed."""
    from armrepro.rl.checkpoint import save_training_state

    def write(tmp: Path) -> None:
        save_training_state(model, tmp)
        (tmp / "state.json").write_text(json.dumps(state))

    prune_checkpoints(run_dir, keep=write_checkpoint(run_dir, model.num_timesteps, chash, write))


def _load_checkpoint(ckpt: Path, cfg: Config) -> tuple[Any, dict[str, Any]]:
    """Model (with replay buffer, env and RNG states) and run state from a checkpoint."""
    from armrepro.rl.checkpoint import load_training_state

    model = load_training_state(ckpt, str(cfg.algo.name))
    return model, json.loads((ckpt / "state.json").read_text())


# --- the run --------------------------------------------------------------------------------
def train_run(cfg: Config, run_dir: str | Path, progress: bool = False) -> dict[str, Any]:
    """Train one controller into ``run_dir`` (resuming or skipping as described above)."""
    run_dir = Path(run_dir)
    chash = config_hash(cfg)
    done = read_done(run_dir)
    if done is not None and done.get("config_hash") == chash:
        print(f"[armrepro] {run_dir}: finished earlier with the same config, skipped", file=sys.stderr)
        return done
    run_dir.mkdir(parents=True, exist_ok=True)
    if done is not None:  # a finished run with another config: its results are stale
        (run_dir / layout.DONE_FILE).unlink()
    handler = logging.FileHandler(run_dir / layout.TRAIN_LOG_FILE)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        return _train(cfg, run_dir, chash, progress)
    finally:
        log.removeHandler(handler)
        handler.close()


def _train(cfg: Config, run_dir: Path, chash: str, progress: bool) -> dict[str, Any]:
    import torch

    from armrepro.rl.build import build_model, make_vec_env
    from armrepro.rl.callbacks import StepCallback
    from armrepro.logs import ReachLogWriter
    from armrepro.task import ArmReachEnv

    torch.set_num_threads(cfg.torch_threads)
    key = run_key(cfg)
    prof = cfg.profile
    points = eval_points(prof.total_timesteps, prof.eval_every)
    versions = library_versions()
    write_atomic(run_dir / layout.CONFIG_FILE, to_yaml(cfg))
    write_atomic(run_dir / layout.VERSIONS_FILE, json.dumps(versions, indent=2))

    ckpt = _latest_checkpoint(run_dir, chash)
    if ckpt is not None:
        model, state = _load_checkpoint(ckpt, cfg)
        log.info("%s: resumed from %s (step %d)", key.relpath, ckpt.name, model.num_timesteps)
    else:
        shutil.rmtree(run_dir / layout.CHECKPOINT_DIR, ignore_errors=True)  # other config's leftovers
        model = build_model(cfg, make_vec_env(cfg), seed=cfg.seed)
        state = {"curve": [], "wall_s": 0.0, "cpu_s": 0.0}
        log.info("%s: new run, config hash %s", key.relpath, chash)
    eval_env = ArmReachEnv(**env_kwargs(cfg))
    policy = lambda obs: model.predict(obs, deterministic=True)[0]  # noqa: E731
    wall0, cpu0 = time.perf_counter() - state["wall_s"], cpu_seconds() - state["cpu_s"]

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=prof.total_timesteps, initial=model.num_timesteps, unit="step",
                   desc=key.condition + f" s={key.strength} seed={key.seed}", dynamic_ncols=True)

    done_points = {row["step"] for row in state["curve"]}
    for target in points:
        if target in done_points:
            continue
        if target > model.num_timesteps:
            model.learn(target - model.num_timesteps, reset_num_timesteps=False, progress_bar=False,
                        callback=StepCallback(bar.update) if bar is not None else None)
        final = target == points[-1]
        if final:
            tmp_model = run_dir / (layout.MODEL_FILE + ".tmp.zip")
            model.save(tmp_model)
            os.replace(tmp_model, run_dir / layout.MODEL_FILE)
            meta = {"config": {k: json.dumps(v) for k, v in config_dict(cfg).items()},
                    "versions": versions, "run": {"relpath": key.relpath, "config_hash": chash}}
            with ReachLogWriter(run_dir / layout.EVAL_LOG_FILE, metadata=meta,
                                upper_arm_length=eval_env.params.upper_arm_length,
                                forearm_length=eval_env.params.endpoint_from_elbow) as writer:
                reaches = run_reaches(policy, eval_env, prof.n_eval_reaches, eval_seed(cfg.seed), log=writer)
        else:
            reaches = run_reaches(policy, eval_env, prof.n_eval_reaches, eval_seed(cfg.seed))
        summary = summarize(reaches)
        row = {"step": int(model.num_timesteps), "sim_minutes": model.num_timesteps * eval_env.params.dt / 60,
               **summary, "wall_s": time.perf_counter() - wall0, "cpu_s": cpu_seconds() - cpu0}
        state["curve"].append(row)
        done_points.add(target)
        pd.DataFrame(state["curve"]).to_csv(run_dir / (layout.CURVE_FILE + ".tmp"), index=False)
        os.replace(run_dir / (layout.CURVE_FILE + ".tmp"), run_dir / layout.CURVE_FILE)
        msg = (f"{key.relpath} step {row['step']}/{prof.total_timesteps}: success "
               f"{row['fraction_success']:.2f}, time to target {row['ttt_median']:.2f} s, "
               f"{row['wall_s']:.0f} s wall")
        log.info(msg)
        if bar is not None:
            bar.set_postfix(success=f"{row['fraction_success']:.2f}")
        else:
            print(f"[armrepro] {msg}", file=sys.stderr, flush=True)
        if not final:
            state["wall_s"], state["cpu_s"] = row["wall_s"], row["cpu_s"]
            _save_checkpoint(run_dir, chash, model, state)
    if bar is not None:
        bar.close()

    last = state["curve"][-1]
    result = {
        "config_hash": chash,
        "run": key.relpath,
        "condition": key.condition,
        "steps": int(model.num_timesteps),
        "fraction_success": last["fraction_success"],
        "ttt_median": last["ttt_median"],
        "trained": bool(last["fraction_success"] > 0),
        "wall_s": last["wall_s"],
        "cpu_s": last["cpu_s"],
        "peak_rss_mb": peak_rss_mb(),
        "versions": versions,
    }
    write_atomic(run_dir / layout.DONE_FILE, json.dumps(result, indent=2))
    shutil.rmtree(run_dir / layout.CHECKPOINT_DIR, ignore_errors=True)
    return result

