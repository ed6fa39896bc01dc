"""``BatchedTrainer``: the K seeds of one condition as stacked tensors, trained by SB3's loop.

The loop is the SB3 backend's (``SB2DDPG`` / ``SB2TD3`` ``learn`` as the run driver drives it),
per seed:

* rollouts of ``train_freq`` steps: uniform random actions while ``num_timesteps <
  learning_starts`` (TD3 warm-up), else the actor's action (plus N(0, ``algo.action_noise_std``) on
  its [-1, 1] value, clipped, when that is set: SB3's ``action_noise``), replaced by a uniform one with
  probability ``random_exploration`` (SB2); the buffer stores the [-1, 1] action; every reach end is
  stored as terminal (``her.handle_timeout_termination=false``), the terminal observation is the
  next observation, and the next reach starts where the arm is;
* after each rollout, once ``num_timesteps > learning_starts``, ``gradient_steps`` batched updates
  (:class:`armrepro.batched.update.BatchedLearner`; TD3's actor/targets every ``policy_delay``-th).

Randomness: every seed has its own streams (env targets: as Gymnasium's ``reset(seed=seed)``;
exploration and replay sampling: numpy Generators; weight init and target noise: torch
Generators), all derived from the seed alone.

The run driver (``armrepro.runs.driver``) owns everything around it: skip and resume, the
evaluation schedule, checkpoints (``save_state`` / ``load_states``: one ``seed_state.pt`` per run
directory) and the artifacts.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, replace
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
from armrepro.config import NON_RESULT_KEYS, Config, env_kwargs

BACKEND = "batched"
CHECKPOINT_FILE = "seed_state.pt"  # one per run directory and checkpoint
#: SeedSequence tags of the per-seed streams (the env stream is Gymnasium's, from the seed itself)
TAG_EXPLORE, TAG_SAMPLE, TAG_INIT, TAG_NOISE, TAG_ACTION_NOISE = 0xB1, 0xB2, 0xB3, 0xB4, 0xB5
GATHER_CHUNK = 25  # batches gathered from the buffers at once (memory vs. numpy call overhead)

def seed_rng(seed: int, tag: int) -> np.random.Generator:
    """numpy Generator of one per-seed stream."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), tag])))


def seed_torch_gen(seed: int, tag: int) -> th.Generator:
    """torch Generator of one per-seed stream."""
    return th.Generator().manual_seed(int(np.random.SeedSequence([int(seed), tag]).generate_state(1)[0]))


def _condition_key(cfg: Config) -> str:
    d = json.loads(json.dumps(asdict(cfg), default=str))
    for k in ("seed", *NON_RESULT_KEYS):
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
        self.action_noise_rngs = [seed_rng(s, TAG_ACTION_NOISE) for s in seeds]  # drawn only if std > 0
        self.action_noise_std = float(a.action_noise_std)
        self.num_timesteps = 0
        self.random_exploration = float(a.random_exploration)
        self.learning_starts = int(a.learning_starts)

    @property
    def n_seeds(self) -> int:
        """K."""
        return len(self.seeds)

    # --- acting -------------------------------------------------------------------------------
    def _actions(self, rnd: np.ndarray, explore_u: np.ndarray,
                 noise: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(env action, buffer action) for every seed, as ``RandomExplorationMixin._sample_action``:
        ``noise`` (K, 6), if given, is added to the policy's [-1, 1] action and clipped (SB3 action_noise)."""
        if self.num_timesteps < self.learning_starts:  # SB3 warm-up: uniform, through scale/unscale
            scaled = scale_action(rnd)
            return unscale_action(scaled), scaled
        with th.no_grad():
            a = self.policy.actor(th.from_numpy(self.obs[:, None, :]))[:, 0].numpy()
        scaled = scale_action(unscale_action(a))
        if noise is not None:
            scaled = np.clip(scaled + noise, -1.0, 1.0).astype(scaled.dtype)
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
        noise = None
        if self.action_noise_std > 0.0:
            noise = np.empty((n_steps, K, 6))
            for k, g in enumerate(self.action_noise_rngs):
                noise[:, k] = g.normal(0.0, self.action_noise_std, size=(n_steps, 6))
        for i in range(n_steps):
            env_a, buf_a = self._actions(rnd[i], explore_u[i], None if noise is None else noise[i])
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

    @property
    def arm_params(self) -> Any:
        """The ``ArmParams`` of the trained arm."""
        return self.env.task.params

    @property
    def arm_states(self) -> np.ndarray:
        """The training arms' current states, (K, 10)."""
        return self.env.x.copy()

    def evaluate(self, n_reaches: int, eval_seeds: Sequence[int], logs: Sequence[Any] | None = None,
                 start_states: np.ndarray | None = None) -> list[pd.DataFrame]:
        """``run_reaches`` tables of every seed on its evaluation env (seeded with ``eval_seeds``; start: ``start_states``)."""
        return run_reaches_batched(self.eval_policy, self.env_kwargs, n_reaches, list(eval_seeds), logs,
                                   start_states)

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
    checkpoint_files = (CHECKPOINT_FILE,)

    def save_state(self, k: int, directory: Path) -> None:
        """Write seed ``k``'s slice of the state into the existing ``directory`` (plain data, no pickled objects)."""
        from armrepro.storage.plainstate import save_torch

        save_torch(Path(directory) / CHECKPOINT_FILE, self.seed_state(k))

    def load_states(self, directories: Sequence[Path]) -> None:
        """Restore every seed (in ``self.seeds`` order) from :meth:`save_state` directories (``weights_only=True``)."""
        from armrepro.storage.plainstate import load_torch

        self.load_seed_states([load_torch(Path(d) / CHECKPOINT_FILE) for d in directories])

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
            "action_noise_rng": self.action_noise_rngs[k].bit_generator.state,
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
        for g, s in zip(self.action_noise_rngs, states):
            g.bit_generator.state = s["action_noise_rng"]


__all__ = ["BACKEND", "CHECKPOINT_FILE", "BatchedTrainer", "seed_rng", "seed_torch_gen"]
