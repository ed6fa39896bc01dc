"""``train_condition``: train the K seeds of one condition together, with the artifacts of ``runs.train``.

The loop is the SB3 backend's (``SB2DDPG`` / ``SB2TD3`` ``learn`` as ``runs.train`` drives it),
per seed:

* rollouts of ``train_freq`` steps: uniform random actions while ``num_timesteps <
  learning_starts`` (TD3 warm-up), else the actor's action, replaced by a uniform one with
  probability ``random_exploration`` (SB2); the buffer stores the [-1, 1] action; every reach end is
  stored as terminal (``her.handle_timeout_termination=false``), the terminal observation is the
  next observation, and the next reach starts where the arm is;
* after each rollout, once ``num_timesteps > learning_starts``, ``gradient_steps`` batched updates
  (:class:`armrepro.batched.update.BatchedLearner`; TD3's actor/targets every ``policy_delay``-th);
* evaluation (exploration off) at step 0, every ``profile.eval_every`` steps and at the end, on
  ``profile.n_eval_reaches`` reaches of an env seeded with ``runs.train.eval_seed(seed)``.

Per run directory (same names and columns as ``runs.train``): ``config.yaml``, ``versions.json``,
``train.log``, ``learning_curve.csv``, ``model.zip`` (the seed's weights copied into the SB3 model
``build_model`` makes, so ``runs.load_controller`` loads it), ``final_eval.mcap`` and, last,
``done.json`` with ``config_hash`` and ``"backend": "batched"``.

    python -m armrepro.batched.train algo=td3 her=true strength=1.0 profile=quick   # all its seeds

Cost: ``wall_s`` / ``cpu_s`` (curve and done.json) and ``peak_rss_mb`` are this seed's share
(condition total / number of seeds trained together); the condition totals are in done.json as
``condition_wall_s`` etc.

Randomness: every seed has its own streams (env targets: as Gymnasium's ``reset(seed=seed)``;
exploration and replay sampling: numpy Generators; weight init and target noise: torch
Generators), all derived from the seed alone, so a seed's results do not depend on which other
seeds are trained with it.

Checkpoints: at every evaluation but the last, each run directory gets
``checkpoints/step_<n>/seed_state.pt`` (its slice of everything: weights, Adam moments, replay
buffer, arm, RNGs, curve). A rerun resumes from the newest step that every unfinished seed has;
older steps are removed only once all seeds have written the new one. Finished runs (done.json
with the same config hash) are skipped; the others are trained together.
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

import numpy as np
import pandas as pd
import torch as th

from armrepro.batched.buffer import (
    BatchedReplayBuffer,
    RewardFn,
    buffer_size_from_config,
    her_spec_from_config,
)
from armrepro.batched.envs import BatchedArmEnv
from armrepro.batched.evaluation import run_reaches_batched
from armrepro.batched.nets import StackedPolicy, scale_action, spec_from_config, to_sb3, unscale_action
from armrepro.batched.update import BatchedLearner, draw_target_noise, update_conf_from_config
from armrepro.config import Config, env_kwargs
from armrepro.runs import layout
from armrepro.runs.artifacts import (
    checkpoint_dir,
    complete_checkpoints,
    cpu_seconds,
    peak_rss_mb,
    prune_checkpoints,
    read_done,
    to_yaml,
    write_atomic,
    write_checkpoint,
)
from armrepro.runs.evaluation import summarize
from armrepro.runs.train import config_dict, config_hash, eval_points, eval_seed, library_versions, run_key

BACKEND = "batched"
_CKPT_FILE = "seed_state.pt"
#: SeedSequence tags of the per-seed streams (the env stream is Gymnasium's, from the seed itself)
TAG_EXPLORE, TAG_SAMPLE, TAG_INIT, TAG_NOISE = 0xB1, 0xB2, 0xB3, 0xB4
GATHER_CHUNK = 25  # batches gathered from the buffers at once (memory vs. numpy call overhead)

def seed_rng(seed: int, tag: int) -> np.random.Generator:
    """numpy Generator of one per-seed stream."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), tag])))


def seed_torch_gen(seed: int, tag: int) -> th.Generator:
    """torch Generator of one per-seed stream."""
    return th.Generator().manual_seed(int(np.random.SeedSequence([int(seed), tag]).generate_state(1)[0]))


def _condition_key(cfg: Config) -> str:
    d = config_dict(cfg)
    for k in ("seed", "progress_bar", "out_root"):
        d.pop(k, None)
    return json.dumps(d, sort_keys=True)


class BatchedTrainer:
    """All the state of K seeds of one condition, and the SB3-style training loop over it."""

    def __init__(self, cfgs: Sequence[Config]) -> None:
        if not cfgs:
            raise ValueError("need at least one config")
        keys = {_condition_key(c) for c in cfgs}
        if len(keys) != 1:
            raise ValueError("train_condition: the configs must differ only in 'seed'")
        seeds = [int(c.seed) for c in cfgs]
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"train_condition: seeds must be distinct, got {seeds}")
        self.cfg, self.seeds, K = cfgs[0], seeds, len(seeds)
        th.set_num_threads(int(self.cfg.torch_threads))
        a = self.cfg.algo
        self.env_kwargs = env_kwargs(self.cfg)
        self.env = BatchedArmEnv(K, self.env_kwargs)
        self.obs = self.env.reset(seeds)  # = the SB3 backend's first reset(seed=cfg.seed)
        self.policy = StackedPolicy(K, spec_from_config(self.cfg))
        self.policy.init_weights([seed_torch_gen(s, TAG_INIT) for s in seeds])
        self.learner = BatchedLearner(self.policy, update_conf_from_config(self.cfg))
        self.buffer = BatchedReplayBuffer(K, buffer_size_from_config(self.cfg), her_spec_from_config(self.cfg),
                                          RewardFn(self.env.task), bool(self.cfg.her.handle_timeout_termination))
        self.explore_rngs = [seed_rng(s, TAG_EXPLORE) for s in seeds]
        self.sample_rngs = [seed_rng(s, TAG_SAMPLE) for s in seeds]
        self.noise_gens = [seed_torch_gen(s, TAG_NOISE) for s in seeds]
        self.num_timesteps = 0
        self.random_exploration = float(a.random_exploration)
        self.learning_starts = int(a.learning_starts)

    @property
    def n_seeds(self) -> int:
        """K."""
        return len(self.seeds)

    # --- acting -------------------------------------------------------------------------------
    def _actions(self, rnd: np.ndarray, explore_u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(env action, buffer action) for every seed, as ``RandomExplorationMixin._sample_action``."""
        if self.num_timesteps < self.learning_starts:  # SB3 warm-up: uniform, through scale/unscale
            scaled = scale_action(rnd)
            return unscale_action(scaled), scaled
        with th.no_grad():
            a = self.policy.actor(th.from_numpy(self.obs[:, None, :]))[:, 0].numpy()
        scaled = scale_action(unscale_action(a))
        env_a, buf_a = unscale_action(scaled), scaled
        mask = explore_u < self.random_exploration
        if mask.any():
            env_a[mask] = rnd[mask]
            buf_a[mask] = scale_action(rnd)[mask]
        return env_a, buf_a

    def collect(self, n_steps: int) -> None:
        """``n_steps`` env steps for every seed, stored in the replay buffers."""
        K = self.n_seeds
        explore_u = np.empty((n_steps, K))
        rnd = np.empty((n_steps, K, 6), dtype=np.float32)
        for k, g in enumerate(self.explore_rngs):  # one draw per seed and rollout
            explore_u[:, k] = g.random(n_steps)
            rnd[:, k] = g.uniform(0.0, 1.0, size=(n_steps, 6)).astype(np.float32)
        for i in range(n_steps):
            env_a, buf_a = self._actions(rnd[i], explore_u[i])
            out = self.env.step(env_a)
            self.buffer.add(self.obs, out.obs, buf_a, out.reward.astype(np.float32), out.terminated,
                            out.truncated, out.penalty)
            ended = out.terminated | out.truncated
            self.obs = self.env.reset_seeds(ended) if ended.any() else out.obs
            self.num_timesteps += 1

    # --- training -----------------------------------------------------------------------------
    def train(self, gradient_steps: int) -> None:
        """``gradient_steps`` batched updates (SB3 ``TD3.train``)."""
        B = int(self.cfg.algo.batch_size)
        idx, goal_idx = self.buffer.sample_indices(self.sample_rngs, gradient_steps, B)
        c = self.learner.conf
        noise = draw_target_noise(self.noise_gens, gradient_steps, B, c.target_policy_noise) \
            if c.target_policy_noise > 0 else None
        for g0 in range(0, gradient_steps, GATHER_CHUNK):
            sl = slice(g0, min(g0 + GATHER_CHUNK, gradient_steps))
            b = self.buffer.gather(idx[sl], goal_idx[sl])
            obs, act, next_obs = th.from_numpy(b.obs), th.from_numpy(b.act), th.from_numpy(b.next_obs)
            rew, done = th.from_numpy(b.rew), th.from_numpy(b.done)
            for j in range(sl.stop - sl.start):
                self.learner.update(obs[j], act[j], next_obs[j], rew[j], done[j],
                                    None if noise is None else noise[g0 + j])

    def learn(self, target: int, on_step: Any = None) -> None:
        """Collect and train until ``num_timesteps == target`` (rollouts of ``train_freq`` steps)."""
        a = self.cfg.algo
        while self.num_timesteps < target:
            n = min(int(a.train_freq), target - self.num_timesteps)
            self.collect(n)
            if on_step is not None:
                on_step(n)
            if self.num_timesteps > 0 and self.num_timesteps > self.learning_starts:
                steps = int(a.gradient_steps) if a.gradient_steps > 0 else n
                self.train(steps)

    # --- evaluation ---------------------------------------------------------------------------
    def eval_policy(self, flat_obs: np.ndarray) -> np.ndarray:
        """Deterministic env actions (K, 6) for flat observations (K, 8), bit-identical to SB3 ``predict``."""
        return unscale_action(self.policy.predict(flat_obs[:, None, :], exact=True)[:, 0])

    def evaluate(self, n_reaches: int, logs: Sequence[Any] | None = None) -> list[pd.DataFrame]:
        """``run_reaches`` tables of every seed on its evaluation env."""
        return run_reaches_batched(self.eval_policy, self.env_kwargs, n_reaches,
                                   [eval_seed(s) for s in self.seeds], logs)

    def sb3_model(self, k: int) -> Any:
        """Seed ``k`` as an SB3 model (``build_model`` for its config, weights copied in)."""
        from armrepro.rl.build import build_model, make_vec_env

        cfg = replace(self.cfg, seed=self.seeds[k])
        model = build_model(cfg, make_vec_env(cfg), seed=cfg.seed)
        to_sb3(self.policy, k, model)
        model.num_timesteps = self.num_timesteps
        model._n_updates = self.learner.n_updates
        th.set_num_threads(int(self.cfg.torch_threads))
        return model

    # --- checkpoints --------------------------------------------------------------------------
    def seed_state(self, k: int) -> dict[str, Any]:
        """Everything of seed ``k`` (slices of the stacked state)."""
        b = self.buffer
        buf = {n: (np.array(v[k]) if isinstance(v, np.ndarray) else v) for n, v in b.state_dict().items()}
        env = self.env.state_dict()
        return {
            "seed": self.seeds[k],
            "num_timesteps": self.num_timesteps,
            "policy": {n: v[k].clone() for n, v in self.policy.state_dict().items()},
            "adam": self.learner.seed_adam_state(k),
            "n_updates": self.learner.n_updates,
            "buffer": buf,
            "env": {n: (v[k] if n in ("flags", "rngs") else np.array(v[k])) for n, v in env.items()},
            "obs": self.obs[k].copy(),
            "explore_rng": self.explore_rngs[k].bit_generator.state,
            "sample_rng": self.sample_rngs[k].bit_generator.state,
            "noise_gen": self.noise_gens[k].get_state(),
        }

    def load_seed_states(self, states: Sequence[dict[str, Any]]) -> None:
        """Restore from :meth:`seed_state` of every seed (in ``self.seeds`` order)."""
        if [s["seed"] for s in states] != self.seeds:
            raise ValueError("checkpoint seeds do not match")
        steps = {s["num_timesteps"] for s in states}
        if len(steps) != 1:
            raise ValueError(f"checkpoints are at different steps: {sorted(steps)}")
        self.num_timesteps = steps.pop()
        self.policy.load_state_dict({n: th.stack([s["policy"][n] for s in states])
                                     for n in self.policy.state_dict()})

        self.learner.load_seed_adam_states([s["adam"] for s in states])
        self.learner.n_updates = int(states[0]["n_updates"])
        buf0 = states[0]["buffer"]
        self.buffer.load_state_dict({n: (np.stack([s["buffer"][n] for s in states])
                                         if isinstance(v, np.ndarray) else v) for n, v in buf0.items()})
        env0 = states[0]["env"]
        self.env.load_state_dict({n: ([s["env"][n] for s in states] if n in ("flags", "rngs")
                                      else np.stack([s["env"][n] for s in states])) for n in env0})
        self.obs = np.stack([s["obs"] for s in states])
        for g, s in zip(self.explore_rngs, states):
            g.bit_generator.state = s["explore_rng"]
        for g, s in zip(self.sample_rngs, states):
            g.bit_generator.state = s["sample_rng"]
        for g, s in zip(self.noise_gens, states):
            g.set_state(s["noise_gen"])


# --- run directories ----------------------------------------------------------------------------
def _ckpt_steps(run_dir: Path, chash: str) -> set[int]:
    return {step for step, d in complete_checkpoints(run_dir, chash).items() if (d / _CKPT_FILE).is_file()}


def _save_checkpoints(trainer: BatchedTrainer, run_dirs: Sequence[Path], hashes: Sequence[str],
                      extra: Sequence[dict[str, Any]]) -> None:
    step = trainer.num_timesteps
    written = []
    for k, (rd, h) in enumerate(zip(run_dirs, hashes)):
        state = {**trainer.seed_state(k), "run": extra[k]}
        written.append(write_checkpoint(rd, step, h, lambda tmp, state=state: th.save(state, tmp / _CKPT_FILE)))
    for rd, keep in zip(run_dirs, written):  # only now that every seed has the new one
        prune_checkpoints(rd, keep)


def _log_line(run_dirs: Sequence[Path], msg: str) -> None:
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    for rd in run_dirs:
        with open(rd / layout.TRAIN_LOG_FILE, "a") as f:
            f.write(f"{stamp} INFO {msg}\n")


def train_condition(cfg_per_seed: list[Config], run_dirs: list[Path], progress: bool = False) -> list[dict[str, Any]]:
    """Train the seeds of one condition together into their run directories; one result per seed."""
    from armrepro.logs import ReachLogWriter

    if len(cfg_per_seed) != len(run_dirs):
        raise ValueError("need one run directory per config")
    run_dirs = [Path(r) for r in run_dirs]
    hashes = [config_hash(c) for c in cfg_per_seed]
    results: list[dict[str, Any] | None] = [None] * len(run_dirs)
    pending = []
    for i, (rd, h) in enumerate(zip(run_dirs, hashes)):
        done = read_done(rd)
        if done is not None and done.get("config_hash") == h:
            print(f"[armrepro] {rd}: finished earlier with the same config, skipped", file=sys.stderr)
            results[i] = done
            continue
        rd.mkdir(parents=True, exist_ok=True)
        if done is not None:
            (rd / layout.DONE_FILE).unlink()
        pending.append(i)
    if not pending:
        return [r for r in results if r is not None]

    cfgs = [cfg_per_seed[i] for i in pending]
    dirs = [run_dirs[i] for i in pending]
    hs = [hashes[i] for i in pending]
    keys = [run_key(c) for c in cfgs]
    trainer = BatchedTrainer(cfgs)
    K = trainer.n_seeds
    prof = trainer.cfg.profile
    points = eval_points(prof.total_timesteps, prof.eval_every)
    versions = {**library_versions(), "backend": BACKEND}
    for c, rd in zip(cfgs, dirs):
        write_atomic(rd / layout.CONFIG_FILE, to_yaml(c))
        write_atomic(rd / layout.VERSIONS_FILE, json.dumps(versions, indent=2))

    common = set.intersection(*[_ckpt_steps(rd, h) for rd, h in zip(dirs, hs)])
    states: list[dict[str, Any]] = [{"curve": [], "wall_s": 0.0, "cpu_s": 0.0} for _ in range(K)]
    if common:
        step = max(common)
        loaded = [th.load(checkpoint_dir(rd, step) / _CKPT_FILE, weights_only=False)
                  for rd in dirs]
        trainer.load_seed_states(loaded)
        states = [s["run"] for s in loaded]
        _log_line(dirs, f"batched K={K}: resumed from step {step}")
    else:
        for rd in dirs:
            shutil.rmtree(rd / layout.CHECKPOINT_DIR, ignore_errors=True)
        _log_line(dirs, f"batched K={K} seeds {trainer.seeds}: new run")
    # condition totals so far (each seed's stored share x K)
    wall0 = time.perf_counter() - states[0]["wall_s"] * K
    cpu0 = cpu_seconds() - states[0]["cpu_s"] * K
    eval_env_task = trainer.env.task

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=prof.total_timesteps, initial=trainer.num_timesteps, unit="step",
                   desc=f"{keys[0].condition} s={keys[0].strength} K={K}", dynamic_ncols=True)
    done_points = {row["step"] for row in states[0]["curve"]}
    for target in points:
        if target in done_points:
            continue
        if target > trainer.num_timesteps:
            trainer.learn(target, on_step=bar.update if bar is not None else None)
        final = target == points[-1]
        writers: list[Any] = []
        if final:
            for k, (c, rd, key, h) in enumerate(zip(cfgs, dirs, keys, hs)):
                model = trainer.sb3_model(k)
                tmp_model = rd / (layout.MODEL_FILE + ".tmp.zip")
                model.save(tmp_model)
                os.replace(tmp_model, rd / layout.MODEL_FILE)
                meta = {"config": {n: json.dumps(v) for n, v in config_dict(c).items()},
                        "versions": versions, "run": {"relpath": key.relpath, "config_hash": h}}
                writers.append(ReachLogWriter(rd / layout.EVAL_LOG_FILE, metadata=meta,
                                              upper_arm_length=eval_env_task.params.upper_arm_length,
                                              forearm_length=eval_env_task.params.endpoint_from_elbow))
            try:
                tables = trainer.evaluate(prof.n_eval_reaches, writers)
            except BaseException:
                for w in writers:
                    w.abort("evaluation failed")
                raise
            for w in writers:
                w.close()
        else:
            tables = trainer.evaluate(prof.n_eval_reaches)
        wall, cpu = (time.perf_counter() - wall0) / K, (cpu_seconds() - cpu0) / K
        for k, (rd, key, st) in enumerate(zip(dirs, keys, states)):
            row = {"step": int(trainer.num_timesteps),
                   "sim_minutes": trainer.num_timesteps * eval_env_task.params.dt / 60,
                   **summarize(tables[k]), "wall_s": wall, "cpu_s": cpu}
            st["curve"].append(row)
            pd.DataFrame(st["curve"]).to_csv(rd / (layout.CURVE_FILE + ".tmp"), index=False)
            os.replace(rd / (layout.CURVE_FILE + ".tmp"), rd / layout.CURVE_FILE)
            msg = (f"{key.relpath} step {row['step']}/{prof.total_timesteps}: success "
                   f"{row['fraction_success']:.2f}, time to target {row['ttt_median']:.2f} s, "
                   f"{wall * K:.0f} s wall (batched, K={K})")
            _log_line([rd], msg)
            if bar is None:
                print(f"[armrepro] {msg}", file=sys.stderr, flush=True)
            if not final:
                st["wall_s"], st["cpu_s"] = wall, cpu
        done_points.add(target)
        if not final:
            _save_checkpoints(trainer, dirs, hs, states)
    if bar is not None:
        bar.close()

    rss = peak_rss_mb()
    for i, c, rd, key, h, st in zip(pending, cfgs, dirs, keys, hs, states):
        last = st["curve"][-1]
        result = {
            "config_hash": h,
            "run": key.relpath,
            "condition": key.condition,
            "steps": int(trainer.num_timesteps),
            "fraction_success": last["fraction_success"],
            "ttt_median": last["ttt_median"],
            "trained": bool(last["fraction_success"] > 0),
            "wall_s": last["wall_s"],
            "cpu_s": last["cpu_s"],
            "peak_rss_mb": rss / K,
            "versions": versions,
            "backend": BACKEND,
            "n_seeds_batched": K,
            "condition_wall_s": last["wall_s"] * K,
            "condition_cpu_s": last["cpu_s"] * K,
            "condition_peak_rss_mb": rss,
        }
        write_atomic(rd / layout.DONE_FILE, json.dumps(result, indent=2))
        shutil.rmtree(rd / layout.CHECKPOINT_DIR, ignore_errors=True)
        results[i] = result
    return [r for r in results if r is not None]


def condition_runs(cfg: Config, seeds: Sequence[int] | None = None) -> tuple[list[Config], list[Path]]:
    """Configs and run directories of a condition's seeds (default: 0 .. profile.n_seeds - 1)."""
    seeds = range(int(cfg.profile.n_seeds)) if seeds is None else seeds
    cfgs = [replace(cfg, seed=int(s)) for s in seeds]
    return cfgs, [layout.run_dir(c.out_root, run_key(c)) for c in cfgs]


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m armrepro.batched.train [overrides]``: every seed of one condition, batched."""
    from armrepro.config import compose_config

    cfg = compose_config(list(sys.argv[1:] if argv is None else argv))
    cfgs, dirs = condition_runs(cfg)
    progress = cfg.progress_bar if cfg.progress_bar is not None else sys.stderr.isatty()
    train_condition(cfgs, dirs, progress=bool(progress))


__all__ = ["BACKEND", "BatchedTrainer", "condition_runs", "main", "seed_rng", "seed_torch_gen", "train_condition"]

if __name__ == "__main__":
    main()
