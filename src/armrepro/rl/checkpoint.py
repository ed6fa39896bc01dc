"""Exact training checkpoints of an SB3 off-policy model: a resumed run equals an uninterrupted one.

What ``model.save`` alone loses, and how it is kept here:

* the replay buffer (HER episode bookkeeping included): ``save_replay_buffer``, reloaded without
  truncating the last trajectory;
* the training env mid-sequence (arm state, target, reach step, its ``np_random``): pickled;
* ``BaseAlgorithm.load`` discards ``_last_obs`` (``force_reset``) and its ``_setup_model`` reseeds
  the global RNGs, the action space and the env's next reset with the run's seed: so the model is
  loaded with ``force_reset=False``, then given a fresh copy of the pickled env, and every RNG
  (numpy, python, torch, the action space's generator used by random exploration) is restored.
"""

from __future__ import annotations

import pickle
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from armrepro.rl.algos import ALGOS

_FILES = ("model.zip", "replay_buffer.pkl", "env.pkl", "rng.pkl")


def save_training_state(model: Any, directory: str | Path) -> None:
    """Write model, replay buffer, env and RNG states into an existing ``directory``."""
    d = Path(directory)
    model.save(d / "model.zip")
    model.save_replay_buffer(d / "replay_buffer.pkl")
    with open(d / "env.pkl", "wb") as f:
        pickle.dump(model.get_env(), f)
    rng = {
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "torch": th.get_rng_state(),
        "action_space": model.action_space.np_random.bit_generator.state,
    }
    with open(d / "rng.pkl", "wb") as f:
        pickle.dump(rng, f)


def load_training_state(directory: str | Path, algo: str, device: str = "cpu") -> Any:
    """Model restored from ``save_training_state``, ready to continue ``learn``."""
    d = Path(directory)
    missing = [n for n in _FILES if not (d / n).exists()]
    if missing:
        raise FileNotFoundError(f"checkpoint {d} is incomplete: missing {missing}")
    env_bytes = (d / "env.pkl").read_bytes()
    model = ALGOS[str(algo)].load(d / "model.zip", env=pickle.loads(env_bytes), device=device,
                                  force_reset=False)
    model.set_env(pickle.loads(env_bytes), force_reset=False)  # load() reseeded the env it was given
    model.load_replay_buffer(d / "replay_buffer.pkl", truncate_last_traj=False)
    with open(d / "rng.pkl", "rb") as f:
        rng = pickle.load(f)
    np.random.set_state(rng["numpy"])
    random.setstate(rng["python"])
    th.set_rng_state(rng["torch"])
    model.action_space.np_random.bit_generator.state = rng["action_space"]
    return model
