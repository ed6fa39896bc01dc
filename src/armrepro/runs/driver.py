"""The run driver: train runs by the paper's protocol, with skip, resume, checkpoints and artifacts.

``train_runs(cfgs)`` trains the seeds of one condition (backend ``sb3``: one model per seed, one
after another; ``batched``: all together) for ``profile.total_timesteps`` env steps, evaluates each
controller (exploration off) on ``profile.n_eval_reaches`` reaches at step 0, every
``profile.eval_every`` steps and at the end, and writes into each run directory
(``armrepro.runs.identity.run_dir_of``):

* ``config.yaml`` (the resolved config), ``versions.json`` (libraries, git commit), ``train.log``;
* ``learning_curve.csv`` (one row per evaluation: step, simulated minutes, fraction success,
  time to target median / IQR over successful reaches, mean return, wall and CPU seconds);
* ``model.zip`` (the final SB3 model), ``final_eval.mcap`` (every reach of the final evaluation);
* ``done.json`` **last**: the config hash, the code fingerprint, the results and the cost.

Skip: a finished run whose config hash and code fingerprint both match is skipped and nothing is
written. A finished run whose code (or whose config, because a code default changed) differs is
*stale*: it is retrained, or kept and reported as stale with ``keep_stale=true``.

Resume: at every evaluation but the last, each run gets a checkpoint (the backend's state of that
seed plus the curve so far), written atomically and marked with the run's identity. A rerun
resumes from the newest step that every unfinished run of the batch has; older checkpoints are
removed only once every run has written the new one. At the end each run keeps its backend state
in ``final_state/`` (marked like a checkpoint), from which extra training resumes exactly
(:mod:`armrepro.runs.extension`); it is safe to delete.

Messages (stderr, ``[armrepro] ...``): ``training <run> -> <dir>`` when a run (or a batched
condition) starts, then what the slow start is doing, and ``done: <run>, final success 0.83,
12.3 min -> <dir>`` per run at the end (wall minutes; a skipped run: ``already done``).

Cost: ``wall_s`` / ``cpu_s`` / ``peak_rss_mb`` are each run's share of the process (the process
totals divided by the K seeds trained together); the totals are in done.json as
``condition_wall_s`` etc.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd

from armrepro.config import Backend, Config
from armrepro.runs import layout
from armrepro.runs.artifacts import (
    checkpoint_dir,
    complete_checkpoints,
    cpu_seconds,
    peak_rss_mb,
    prune_checkpoints,
    to_yaml,
    write_atomic,
    write_checkpoint,
    write_final_state,
)
from armrepro.runs.backends import eval_start
from armrepro.runs.done_record import DoneRecord, read_done_or_none, write_done
from armrepro.runs.evaluation import summarize
from armrepro.runs.identity import (
    claim_variant,
    code_fingerprint,
    config_dict,
    config_hash,
    library_versions,
    run_dir_of,
    run_key,
    stale_reason,
)
from armrepro.runs.schedule import eval_points, eval_seed

STATE_FILE = "state.json"  # the driver's part of a checkpoint: the curve so far and the cost


def _say(msg: str) -> None:
    print(f"[armrepro] {msg}", file=sys.stderr, flush=True)


def _label(key: Any) -> str:
    """``td3 her=true strength=1.0 seed=0``: a run's coordinates as on the command line."""
    return f"{key.algo} her={str(key.her).lower()} strength={float(key.strength)} seed={key.seed}"


def _say_done(result: dict[str, Any], key: Any, rd: Path) -> None:
    """The one-line summary of a trained run: final success, wall minutes, directory."""
    k = int(result.get("n_seeds_batched", 1))
    minutes = (result["condition_wall_s"] if k > 1 else result["wall_s"]) / 60
    together = f" ({k} seeds batched)" if k > 1 else ""
    _say(f"done: {_label(key)}, final success {result['fraction_success']:.2f}, "
         f"{minutes:.1f} min{together} -> {rd}")


def _kernel_cached() -> bool:
    """Does numba's cache hold the compiled arm kernel (no compilation at the first env step)?"""
    import armrepro.arm

    # numba caches next to the source, or (read-only install) in NUMBA_CACHE_DIR / the user's cache
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")
    places = [Path(cache_dir)] if cache_dir else [Path(armrepro.arm.__file__).parent / "__pycache__",
                                                  Path.home() / ".cache" / "numba"]
    return any(next(d.rglob("kernel.*.nbi"), None) is not None for d in places if d.is_dir())


def _log_line(run_dirs: Sequence[Path], msg: str) -> None:
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    for rd in run_dirs:
        with open(rd / layout.TRAIN_LOG_FILE, "a") as f:
            f.write(f"{stamp} INFO {msg}\n")


def run_status(cfg: Config, run_dir: Path) -> tuple[str, dict[str, Any] | None]:
    """("finished" | "stale" | "todo", done.json's object or None) of the run ``cfg`` in ``run_dir``.

    A done.json that cannot be read as a record (``armrepro.runs.done_record``: damaged) is "todo".
    """
    done = read_done_or_none(run_dir / layout.DONE_FILE)
    if done is None:
        return "todo", None
    return ("finished" if stale_reason(done, config_hash(cfg)) is None else "stale"), done.as_dict()


def train_runs(cfgs: Sequence[Config], run_dirs: Sequence[str | Path] | None = None,
               progress: bool = False) -> list[dict[str, Any]]:
    """Train the runs ``cfgs`` (seeds of one condition) into ``run_dirs``; one result dict per run.

    ``run_dirs`` defaults to each config's own directory (``identity.run_dir_of``, which also
    records its variant). With backend ``sb3`` the runs are trained one after another.
    """
    cfgs = list(cfgs)
    if not cfgs:
        return []
    if run_dirs is None:
        for c in cfgs:
            claim_variant(c)
        run_dirs = [run_dir_of(c) for c in cfgs]
    dirs = [Path(r) for r in run_dirs]
    if len(dirs) != len(cfgs):
        raise ValueError("need one run directory per config")
    if cfgs[0].backend == Backend.sb3 and len(cfgs) > 1:
        return [r for c, d in zip(cfgs, dirs) for r in train_runs([c], [d], progress)]

    results: list[dict[str, Any] | None] = [None] * len(cfgs)
    pending, stale = [], []
    for i, (c, rd) in enumerate(zip(cfgs, dirs)):
        status, done = run_status(c, rd)
        if status == "finished":
            _say(f"done: {_label(run_key(c))}, already done (finished earlier with the same config and code), "
                 f"skipped -> {rd}")
            if (rd / layout.CHECKPOINT_DIR).exists():  # killed between done.json and the clean-up
                shutil.rmtree(rd / layout.CHECKPOINT_DIR, ignore_errors=True)
            results[i] = done
        elif status == "stale" and c.keep_stale:
            _say(f"{rd}: STALE (trained by other code or config), kept because keep_stale=true")
            results[i] = {**done, "stale": True}
        else:
            if status == "stale":
                stale.append(rd)
            pending.append(i)
    if stale:
        _say(f"{len(stale)} run(s) are stale: the code changed since they were trained "
             f"(current code {code_fingerprint()['id']}); retraining them (keep_stale=true keeps them)")
    if pending:
        trained = _train([cfgs[i] for i in pending], [dirs[i] for i in pending], progress)
        for i, r in zip(pending, trained):
            results[i] = r
    return [r for r in results if r is not None]


def train_run(cfg: Config, run_dir: str | Path | None = None, progress: bool = False) -> dict[str, Any]:
    """Train one run (see :func:`train_runs`)."""
    return train_runs([cfg], None if run_dir is None else [run_dir], progress)[0]


def _train(cfgs: list[Config], dirs: list[Path], progress: bool) -> list[dict[str, Any]]:
    """Train (or resume) the given unfinished runs of one condition together."""
    k0 = run_key(cfgs[0])
    if len(cfgs) == 1:
        _say(f"training {_label(k0)} ({cfgs[0].backend}, {cfgs[0].profile.name} profile) -> {dirs[0]}")
    else:
        seeds = ", ".join(str(c.seed) for c in cfgs)
        _say(f"training {k0.algo} her={str(k0.her).lower()} strength={float(k0.strength)} seeds {seeds} "
             f"({cfgs[0].backend}, {len(cfgs)} seeds together, {cfgs[0].profile.name} profile) -> "
             f"{dirs[0].parent}/seed=*")
    # the slow part of a start (~5-10 s): torch + stable-baselines3 imports, the kernel's first load
    kernel = "compiling the arm kernel (once, cached)" if not _kernel_cached() else "loading the arm kernel"
    _say(f"starting: importing torch and stable-baselines3, {kernel} ...")
    from armrepro.logs import ReachLogWriter
    from armrepro.runs.backends import make_backend

    for rd in dirs:
        rd.mkdir(parents=True, exist_ok=True)
        (rd / layout.DONE_FILE).unlink(missing_ok=True)
    fp = code_fingerprint()
    hashes = [config_hash(c) for c in cfgs]
    idents = [f"{h}.{fp['id']}" for h in hashes]  # what a checkpoint is marked with: config and code
    keys = [run_key(c) for c in cfgs]
    backend = make_backend(cfgs)
    K = len(cfgs)
    bname = str(cfgs[0].backend)
    prof = cfgs[0].profile
    points = eval_points(prof.total_timesteps, prof.eval_every)
    versions = {**library_versions(), "backend": bname}
    for c, rd in zip(cfgs, dirs):
        write_atomic(rd / layout.CONFIG_FILE, to_yaml(c))
        write_atomic(rd / layout.VERSIONS_FILE, json.dumps(versions, indent=2))

    def ckpt_steps(rd: Path, ident: str) -> set[int]:
        return {s for s, d in complete_checkpoints(rd, ident).items()
                if all((d / f).exists() for f in backend.checkpoint_files)}

    common = set.intersection(*[ckpt_steps(rd, h) for rd, h in zip(dirs, idents)])
    states: list[dict[str, Any]] = [{"curve": [], "wall_s": 0.0, "cpu_s": 0.0} for _ in range(K)]
    resumed = False
    for step in sorted(common, reverse=True):  # newest first; an unreadable one is dropped
        ckpts = [checkpoint_dir(rd, step) for rd in dirs]
        try:
            backend.load_states(ckpts)
            states = [json.loads((d / STATE_FILE).read_text()) for d in ckpts]
        except Exception as e:  # noqa: BLE001 - any unreadable checkpoint: fall back to an older one
            msg = f"checkpoint at step {step} is unreadable ({type(e).__name__}: {e}); dropped"
            _say(f"{dirs[0].parent}: {msg}")
            _log_line(dirs, msg)
            for d in ckpts:
                shutil.rmtree(d, ignore_errors=True)
            backend = make_backend(cfgs)  # a half-restored backend is not reused
            states = [{"curve": [], "wall_s": 0.0, "cpu_s": 0.0} for _ in range(K)]
            continue
        _log_line(dirs, f"{bname} K={K}: resumed from step {step}")
        resumed = True
        break
    if not resumed:
        for rd in dirs:
            shutil.rmtree(rd / layout.CHECKPOINT_DIR, ignore_errors=True)  # other identities' leftovers
        _log_line(dirs, f"{bname} K={K} seeds {backend.seeds}: new run, code {fp['id']}")
    # process totals so far (each run's stored share x K)
    wall0 = time.perf_counter() - states[0]["wall_s"] * K
    cpu0 = cpu_seconds() - states[0]["cpu_s"] * K
    params = backend.arm_params
    seeds_eval = [eval_seed(c.seed) for c in cfgs]

    bar = None
    last_eval = ""  # the bar's postfix: simulated minutes and the last evaluation's success
    on_step = None
    if progress:
        from tqdm import tqdm

        k0 = keys[0]
        desc = f"{k0.condition} s={k0.strength} " + (f"seed={k0.seed}" if K == 1 else f"K={K}")
        bar = tqdm(total=prof.total_timesteps, initial=backend.num_timesteps, unit="step", desc=desc,
                   dynamic_ncols=True)

        def on_step(n: int) -> None:
            bar.update(n)
            bar.set_postfix_str(f"{bar.n * params.dt / 60:.1f} sim min{last_eval}", refresh=False)
    done_points = {row["step"] for row in states[0]["curve"]}
    for target in points:
        if target in done_points:
            continue
        backend.learn(target, on_step=on_step)
        final = target == points[-1]
        if final:
            writers: list[Any] = []
            for k, (c, rd, key, h) in enumerate(zip(cfgs, dirs, keys, hashes)):
                tmp_model = rd / (layout.MODEL_FILE + ".tmp.zip")
                backend.sb3_model(k).save(tmp_model)
                os.replace(tmp_model, rd / layout.MODEL_FILE)
                meta = {"config": {n: json.dumps(v) for n, v in config_dict(c).items()},
                        "versions": versions,
                        "run": {"relpath": key.relpath, "config_hash": h, "code_fingerprint": fp["id"]}}
                writers.append(ReachLogWriter(rd / layout.EVAL_LOG_FILE, metadata=meta,
                                              upper_arm_length=params.upper_arm_length,
                                              forearm_length=params.endpoint_from_elbow))
            try:
                tables = backend.evaluate(prof.n_eval_reaches, seeds_eval, writers, eval_start(cfgs[0], backend))
            except BaseException:
                for w in writers:
                    w.abort("evaluation failed")
                raise
            for w in writers:
                w.close()
        else:
            tables = backend.evaluate(prof.n_eval_reaches, seeds_eval, None, eval_start(cfgs[0], backend))
        wall, cpu = (time.perf_counter() - wall0) / K, (cpu_seconds() - cpu0) / K
        for k, (rd, key, st) in enumerate(zip(dirs, keys, states)):
            row = {"step": int(backend.num_timesteps), "sim_minutes": backend.num_timesteps * params.dt / 60,
                   **summarize(tables[k]), "wall_s": wall, "cpu_s": cpu}
            st["curve"].append(row)
            pd.DataFrame(st["curve"]).to_csv(rd / (layout.CURVE_FILE + ".tmp"), index=False)
            os.replace(rd / (layout.CURVE_FILE + ".tmp"), rd / layout.CURVE_FILE)
            msg = (f"{key.relpath} step {row['step']}/{prof.total_timesteps}: success "
                   f"{row['fraction_success']:.2f}, time to target {row['ttt_median']:.2f} s, "
                   f"{wall * K:.0f} s wall ({bname}, K={K})")
            _log_line([rd], msg)
            if bar is None:
                _say(msg)
            if not final:
                st["wall_s"], st["cpu_s"] = wall, cpu
        if bar is not None:
            success = sum(st["curve"][-1]["fraction_success"] for st in states) / K
            last_eval = f", last eval {success:.2f} success" + (" (mean of seeds)" if K > 1 else "")
            bar.set_postfix_str(f"{backend.num_timesteps * params.dt / 60:.1f} sim min{last_eval}")
        done_points.add(target)
        if not final:
            _save_checkpoints(backend, dirs, idents, states)
    if bar is not None:
        bar.close()

    for k, (rd, h) in enumerate(zip(dirs, idents)):  # the end state, for extra training (runs.extension)
        write_final_state(rd, h, lambda tmp, k=k: backend.save_state(k, tmp))
    rss = peak_rss_mb()
    results = []
    for h, rd, key, st in zip(hashes, dirs, keys, states):
        last = st["curve"][-1]
        record = DoneRecord(
            config_hash=h,
            code_fingerprint=fp["id"],
            code=fp,
            run=key.relpath,
            condition=key.condition,
            steps=int(backend.num_timesteps),
            fraction_success=last["fraction_success"],
            ttt_median=last["ttt_median"],
            trained=bool(last["fraction_success"] > 0),
            wall_s=last["wall_s"],
            cpu_s=last["cpu_s"],
            peak_rss_mb=rss / K,
            versions=versions,
            backend=bname,
            n_seeds_batched=K,
            condition_wall_s=last["wall_s"] * K,
            condition_cpu_s=last["cpu_s"] * K,
            condition_peak_rss_mb=rss,
        )
        write_done(rd / layout.DONE_FILE, record)
        shutil.rmtree(rd / layout.CHECKPOINT_DIR, ignore_errors=True)
        result = record.as_dict()
        results.append(result)
        _say_done(result, key, rd)
    return results


def _save_checkpoints(backend: Any, dirs: Sequence[Path], idents: Sequence[str],
                      states: Sequence[dict[str, Any]]) -> None:
    """One checkpoint per run at the backend's step; older ones pruned once all are written."""
    step = backend.num_timesteps
    written = []
    for k, (rd, h, st) in enumerate(zip(dirs, idents, states)):
        def write(tmp: Path, k: int = k, st: dict[str, Any] = st) -> None:
            backend.save_state(k, tmp)
            (tmp / STATE_FILE).write_text(json.dumps(st))

        written.append(write_checkpoint(rd, step, h, write))
    for rd, keep in zip(dirs, written):
        prune_checkpoints(rd, keep)


def condition_configs(cfg: Config, seeds: Sequence[int] | None = None) -> list[Config]:
    """The configs of a condition's seeds (default: 0 .. profile.n_seeds - 1)."""
    seeds = range(int(cfg.profile.n_seeds)) if seeds is None else seeds
    return [replace(cfg, seed=int(s)) for s in seeds]


__all__ = ["STATE_FILE", "condition_configs", "run_status", "train_run", "train_runs"]
