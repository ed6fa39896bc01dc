"""Extra training (paper §IV.A): finished runs trained on for more steps, resumed from their own end state.

The paper gave some controllers "additional training time": the borderline ones ("able to learn to
acquire nearly 100 % of targets") and the motionless ones ("did not improve results"). Every run
the driver finishes keeps its backend state in ``final_state/`` (weights, optimizers, replay
buffer, env and RNG states; no pickles). :func:`extend_runs` rebuilds the runs of one condition
from their configs, restores that state and trains on to ``total_timesteps + extra_steps`` with
the run's protocol: an evaluation every ``profile.eval_every`` steps on the run's own evaluation
seed. Resumption is exact: the curve after the restore equals, row for row, that of a run trained
for the longer budget in one go (``tests/test_extension.py``).

Each extended run writes into its own directory (never the original run's): ``config.yaml``,
``learning_curve.csv`` (the original curve, then the extra evaluations), ``model.zip`` and
``done.json`` last, which records the original run, its code fingerprint and this module's own
digest. A finished extension with the same original run, steps and code is skipped.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from armrepro.config import Backend, Config
from armrepro.runs import layout
from armrepro.runs.artifacts import CHECKPOINT_COMPLETE, cpu_seconds, read_done, to_yaml, write_atomic
from armrepro.runs.evaluation import summarize
from armrepro.runs.identity import code_fingerprint, config_hash
from armrepro.runs.schedule import eval_seed


def module_digest() -> str:
    """sha256 (16 hex) of this module's source: part of an extension's identity with the code fingerprint."""
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16]


def extension_points(total: int, every: int, extra_steps: int) -> list[int]:
    """Env steps of the extra evaluations: every ``every`` steps after ``total``, and ``total + extra_steps``."""
    if extra_steps < 1:
        raise ValueError(f"extra_steps must be >= 1, got {extra_steps}")
    end = total + extra_steps
    pts = list(range(total + every, end, every))
    return pts + [end]


def _identity(run_dir: Path, extra_steps: int) -> dict[str, Any]:
    done = read_done(run_dir)
    if done is None:
        raise FileNotFoundError(f"{run_dir}: not a finished run (no {layout.DONE_FILE})")
    return {"source_run": run_dir.as_posix(), "source_config_hash": done["config_hash"],
            "source_code_fingerprint": done["code_fingerprint"], "extra_steps": int(extra_steps),
            "code_fingerprint": code_fingerprint()["id"], "extension_digest": module_digest()}


def is_finished(out_dir: Path, run_dir: Path, extra_steps: int) -> bool:
    """Whether ``out_dir`` holds a finished extension of ``run_dir`` by ``extra_steps`` with this code."""
    done = read_done(out_dir)
    return done is not None and done.get("identity") == _identity(run_dir, extra_steps)


def _check_state(run_dir: Path, cfg: Config) -> Path:
    """The run's ``final_state/``, checked to be complete and written by this config and code."""
    state = run_dir / layout.FINAL_STATE_DIR
    marker = state / CHECKPOINT_COMPLETE
    if not marker.is_file():
        raise FileNotFoundError(f"{run_dir}: no complete {layout.FINAL_STATE_DIR}/ (trained before runs kept "
                                f"their end state, or it was deleted): retrain the run to extend it")
    from armrepro.runs.equivalence import same_code

    want = f"{config_hash(cfg)}.{code_fingerprint()['id']}"
    got_hash, _, got_fp = marker.read_text().partition(".")
    if got_hash != config_hash(cfg) or not same_code(got_fp, code_fingerprint()["id"]):
        raise ValueError(f"{run_dir}: {layout.FINAL_STATE_DIR}/ was written by another config or code "
                         f"({marker.read_text()}, now {want}); its run is stale")
    return state


def extend_runs(cfgs: Sequence[Config], run_dirs: Sequence[Path], out_dirs: Sequence[Path],
                extra_steps: int) -> list[dict[str, Any]]:
    """Train the finished runs ``cfgs`` (seeds of one condition, in ``run_dirs``) ``extra_steps`` more env steps.

    Writes each extension into ``out_dirs``; returns one done.json dict per run. Finished
    extensions are skipped (their done.json is returned).
    """
    from armrepro.runs.backends import eval_start, make_backend

    cfgs, run_dirs, out_dirs = list(cfgs), [Path(d) for d in run_dirs], [Path(d) for d in out_dirs]
    if not (len(cfgs) == len(run_dirs) == len(out_dirs)) or not cfgs:
        raise ValueError("need one run directory and one output directory per config, and at least one")
    if cfgs[0].backend == Backend.sb3 and len(cfgs) > 1:  # one model per process: one run after another
        return [r for c, d, o in zip(cfgs, run_dirs, out_dirs) for r in extend_runs([c], [d], [o], extra_steps)]
    todo = [i for i in range(len(cfgs)) if not is_finished(out_dirs[i], run_dirs[i], extra_steps)]
    results: dict[int, dict[str, Any]] = {i: read_done(out_dirs[i]) for i in range(len(cfgs)) if i not in todo}
    if todo:
        sub = [cfgs[i] for i in todo]
        states = [_check_state(run_dirs[i], cfgs[i]) for i in todo]
        t0, c0 = time.perf_counter(), cpu_seconds()
        backend = make_backend(sub)
        backend.load_states(states)
        prof = sub[0].profile
        start = int(backend.num_timesteps)
        if start != prof.total_timesteps:
            raise ValueError(f"{run_dirs[todo[0]]}: end state at step {start}, expected {prof.total_timesteps}")
        curves = [pd.read_csv(run_dirs[i] / layout.CURVE_FILE).to_dict("records") for i in todo]
        seeds_eval = [eval_seed(c.seed) for c in sub]
        dt = backend.arm_params.dt
        for d, c in zip((out_dirs[i] for i in todo), sub):
            d.mkdir(parents=True, exist_ok=True)
            (d / layout.DONE_FILE).unlink(missing_ok=True)
            write_atomic(d / layout.CONFIG_FILE, to_yaml(c))
        for target in extension_points(prof.total_timesteps, prof.eval_every, extra_steps):
            backend.learn(target)
            tables = backend.evaluate(prof.n_eval_reaches, seeds_eval, None, eval_start(sub[0], backend))
            wall, cpu = (time.perf_counter() - t0) / len(sub), (cpu_seconds() - c0) / len(sub)
            for k, curve in enumerate(curves):
                curve.append({"step": int(backend.num_timesteps), "sim_minutes": backend.num_timesteps * dt / 60,
                              **summarize(tables[k]), "wall_s": wall, "cpu_s": cpu})
        for k, i in enumerate(todo):
            d = out_dirs[i]
            pd.DataFrame(curves[k]).to_csv(d / (layout.CURVE_FILE + ".tmp"), index=False)
            os.replace(d / (layout.CURVE_FILE + ".tmp"), d / layout.CURVE_FILE)
            tmp_model = d / (layout.MODEL_FILE + ".tmp.zip")
            backend.sb3_model(k).save(tmp_model)
            os.replace(tmp_model, d / layout.MODEL_FILE)
            before = next(r for r in reversed(curves[k]) if r["step"] == prof.total_timesteps)
            last = curves[k][-1]
            result = {"identity": _identity(run_dirs[i], extra_steps), "steps": int(backend.num_timesteps),
                      "fraction_success_before": before["fraction_success"],
                      "fraction_success": last["fraction_success"], "ttt_median": last["ttt_median"],
                      "extra_wall_s": (time.perf_counter() - t0) / len(sub),
                      "extra_cpu_s": (cpu_seconds() - c0) / len(sub), "n_seeds_batched": len(sub)}
            write_atomic(d / layout.DONE_FILE, json.dumps(result, indent=2))
            results[i] = result
    return [results[i] for i in range(len(cfgs))]


__all__ = ["extend_runs", "extension_points", "is_finished", "module_digest"]
