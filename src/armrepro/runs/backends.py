"""The training backends behind the run driver: one interface, two implementations.

A backend holds the training state of K seeds of one condition and can: ``learn`` to a step,
``evaluate`` every seed (exploration off), ``save_state`` / ``load_states`` a checkpoint per seed,
and give each seed as a stable-baselines3 model (``sb3_model``, saved as ``model.zip``).

* ``sb3``: :class:`Sb3Backend`, one stable-baselines3 model (K = 1).
* ``batched``: :class:`armrepro.batched.trainer.BatchedTrainer`, K seeds as stacked tensors.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd

from armrepro.config import Backend, Config, env_kwargs


class TrainingBackend(Protocol):
    """What the run driver needs from a backend (K seeds of one condition)."""

    seeds: list[int]
    checkpoint_files: tuple[str, ...]  # files every complete checkpoint directory of a seed holds

    @property
    def num_timesteps(self) -> int: ...  # env steps taken per seed

    @property
    def arm_params(self) -> Any: ...  # ArmParams of the trained arm

    def learn(self, target: int, on_step: Callable[[int], None] | None = None) -> None: ...

    @property
    def arm_states(self) -> np.ndarray: ...  # (K, 10) training arms' current states

    def evaluate(self, n_reaches: int, eval_seeds: Sequence[int], logs: Sequence[Any] | None = None,
                 start_states: np.ndarray | None = None) -> list[pd.DataFrame]: ...

    def save_state(self, k: int, directory: Path) -> None: ...

    def load_states(self, directories: Sequence[Path]) -> None: ...

    def sb3_model(self, k: int) -> Any: ...


class Sb3Backend:
    """One stable-baselines3 model (``SB2DDPG`` / ``SB2TD3``) and its evaluation env."""

    #: weights + optimizers (torch, weights_only), replay buffer and env / RNG / counters (npz, no pickle)
    checkpoint_files = ("policy.pt", "replay_buffer.npz", "training_state.npz")  # = rl.checkpoint.FILES

    def __init__(self, cfgs: Sequence[Config]) -> None:
        import torch

        from armrepro.rl.build import build_model, make_vec_env
        from armrepro.task import ArmReachEnv

        if len(cfgs) != 1:
            raise ValueError(f"backend sb3 trains one seed per process, got {len(cfgs)} configs")
        self.cfg = cfgs[0]
        self.seeds = [int(self.cfg.seed)]
        torch.set_num_threads(self.cfg.torch_threads)
        self.model = build_model(self.cfg, make_vec_env(self.cfg), seed=self.cfg.seed)
        self.eval_env = ArmReachEnv(**env_kwargs(self.cfg))

    @property
    def num_timesteps(self) -> int:
        """Env steps taken."""
        return int(self.model.num_timesteps)

    @property
    def arm_params(self) -> Any:
        """The ``ArmParams`` of the trained arm."""
        return self.eval_env.params

    def learn(self, target: int, on_step: Callable[[int], None] | None = None) -> None:
        """``model.learn`` until ``num_timesteps == target``."""
        from armrepro.rl.callbacks import StepCallback

        if target > self.num_timesteps:
            self.model.learn(target - self.num_timesteps, reset_num_timesteps=False, progress_bar=False,
                             callback=StepCallback(on_step) if on_step is not None else None)

    @property
    def arm_states(self) -> np.ndarray:
        """The training arm's current state, (1, 10)."""
        return self.model.get_env().envs[0].unwrapped.state[None, :]

    def evaluate(self, n_reaches: int, eval_seeds: Sequence[int], logs: Sequence[Any] | None = None,
                 start_states: np.ndarray | None = None) -> list[pd.DataFrame]:
        """The ``run_reaches`` table of the deterministic policy (one seed); ``start_states`` (1, 10) or None."""
        from armrepro.runs.evaluation import run_reaches

        policy = lambda obs: self.model.predict(obs, deterministic=True)[0]  # noqa: E731
        log = logs[0] if logs else None
        start = None if start_states is None else np.asarray(start_states)[0]
        return [run_reaches(policy, self.eval_env, n_reaches, int(eval_seeds[0]), log=log, start_state=start)]

    def save_state(self, k: int, directory: Path) -> None:
        """Weights, optimizers, replay buffer, env and RNG states into the existing ``directory`` (no pickles)."""
        from armrepro.rl.checkpoint import save_training_state

        save_training_state(self.model, directory)

    def load_states(self, directories: Sequence[Path]) -> None:
        """Rebuild the model from the config and restore it (and every RNG) from a :meth:`save_state` directory."""
        from armrepro.rl.checkpoint import load_training_state

        self.model = load_training_state(directories[0], self.cfg)

    def sb3_model(self, k: int) -> Any:
        """The model itself."""
        return self.model


def make_backend(cfgs: Sequence[Config]) -> TrainingBackend:
    """The backend ``cfgs[0].backend`` holding the seeds of ``cfgs`` (one condition)."""
    backend = cfgs[0].backend
    if any(c.backend != backend for c in cfgs):
        raise ValueError("make_backend: every config must name the same backend")
    if backend == Backend.sb3:
        return Sb3Backend(cfgs)
    from armrepro.batched.trainer import BatchedTrainer

    return BatchedTrainer(cfgs)


def eval_start(cfg: Config, backend: TrainingBackend) -> np.ndarray | None:
    """Where the evaluations of ``backend``'s runs start: its training arms' states (K, 10) under
    ``evaluation.start=training``, else None (the seeded rest posture)."""
    return backend.arm_states if str(cfg.evaluation.start) == "training" else None


def saved_arm_state(directory: Path) -> np.ndarray:
    """The training arm's state (10,) [rad, rad/s, -] saved in a :meth:`TrainingBackend.save_state` directory of
    either backend, read with the weights-only / no-pickle loaders; ValueError if it is not 10 finite numbers."""
    from armrepro.batched.trainer import CHECKPOINT_FILE
    from armrepro.storage.plainstate import load_npz, load_torch
    from armrepro.rl.checkpoint import TRAINING_STATE_FILE

    directory = Path(directory)
    if (directory / CHECKPOINT_FILE).is_file():  # batched backend
        x = np.asarray(load_torch(directory / CHECKPOINT_FILE)["env"]["x"], dtype=np.float64)
    else:  # sb3 backend: the Monitor-wrapped training env's arm
        x = np.asarray(load_npz(directory / TRAINING_STATE_FILE)["env"]["envs"][0]["arm"]["_x"], dtype=np.float64)[0]
    if x.shape != (10,) or not np.all(np.isfinite(x)):
        raise ValueError(f"the saved arm state is not 10 finite numbers: {x!r}")
    return x


__all__ = ["Sb3Backend", "TrainingBackend", "eval_start", "make_backend", "saved_arm_state"]
