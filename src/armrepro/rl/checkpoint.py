"""Exact training checkpoints of an SB3 off-policy model, as plain data: a resumed run equals an uninterrupted one.

A checkpoint directory holds three files, none of them read by unpickling (:mod:`armrepro.storage.plainstate`):

* :data:`POLICY_FILE` (``torch.save``, read with ``weights_only=True``): the state dicts SB3 itself
  saves (``model._get_torch_save_params()``: the policy with actor, critic and their targets,
  ``actor.optimizer``, ``critic.optimizer``) and any extra torch variables;
* :data:`BUFFER_FILE` (``.npz``, read with ``allow_pickle=False``): the replay buffer's arrays
  (observation dicts, actions, rewards, dones, timeouts; HER: the stored infos, ``ep_start``,
  ``ep_length``, ``_current_ep_start``) and ``pos`` / ``full``;
* :data:`TRAINING_STATE_FILE` (``.npz``): the model's counters and last observation (:data:`MODEL_FIELDS`),
  the training env mid-sequence (``DummyVecEnv`` buffers, ``Monitor`` counters, the arm state,
  target, reach clock and ``np_random`` of ``ArmReachEnv``) and every RNG: numpy's and python's
  global ones, torch's, and the action space's generator (random exploration).

Resuming rebuilds the model as training does (``build_model(cfg, make_vec_env(cfg), cfg.seed)``),
then overwrites all of the above; the global RNGs come last, since building reseeds them.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.utils import get_device

from armrepro.config import Config
from armrepro.storage.plainstate import StateFileError, load_npz, load_torch, save_npz, save_torch

POLICY_FILE = "policy.pt"
BUFFER_FILE = "replay_buffer.npz"
TRAINING_STATE_FILE = "training_state.npz"
FILES = (POLICY_FILE, BUFFER_FILE, TRAINING_STATE_FILE)

#: attributes of the SB3 model that change while it trains (the rest follow from the config)
MODEL_FIELDS = ("num_timesteps", "_total_timesteps", "_num_timesteps_at_start", "_episode_num", "_n_updates",
                "_current_progress_remaining", "_last_obs", "_last_original_obs", "_last_episode_starts",
                "ep_info_buffer", "ep_success_buffer")
#: replay-buffer scalars; every array (and dict of arrays) attribute of the buffer is saved as well
BUFFER_SCALARS = ("pos", "full")
#: ``DummyVecEnv`` buffers of the last step and the seeds / options of its next reset (not ``actions``:
#: ``step_async`` sets it before every step)
VEC_ENV_FIELDS = ("buf_obs", "buf_dones", "buf_rews", "buf_infos", "reset_infos", "_seeds", "_options")
#: ``Monitor`` episode statistics (they feed ``ep_info_buffer``)
MONITOR_FIELDS = ("t_start", "rewards", "needs_reset", "episode_returns", "episode_lengths", "episode_times",
                  "total_steps", "current_reset_info")
#: ``ArmReachEnv`` state between steps (its ``np_random`` is saved as a bit-generator state)
ARM_ENV_FIELDS = ("_x", "_x_next", "_u", "_has_state", "_goal", "_goal_xy", "_flags", "_t", "_done",
                  "_np_random_seed")


def save_training_state(model: Any, directory: str | Path) -> None:
    """Write weights, optimizer states, replay buffer, env and RNG states into an existing ``directory``."""
    d = Path(directory)
    from stable_baselines3.common.noise import NormalActionNoise

    if model.action_noise is not None and type(model.action_noise) is not NormalActionNoise:
        raise TypeError("save_training_state: this action noise has a state of its own, not checkpointed "
                        "(only the stateless NormalActionNoise of rl.build.action_noise is supported)")
    save_torch(d / POLICY_FILE, _torch_state(model))
    save_npz(d / BUFFER_FILE, _buffer_state(model.replay_buffer))
    save_npz(d / TRAINING_STATE_FILE, {
        "model": {n: getattr(model, n) for n in MODEL_FIELDS},
        "env": _env_state(model.get_env()),
        "rng": {"numpy": np.random.get_state(), "python": random.getstate(), "torch": th.get_rng_state(),
                "action_space": _generator_state(model.action_space._np_random)},
    })


def load_training_state(directory: str | Path, cfg: Config, device: str = "cpu") -> Any:
    """The model of ``cfg`` restored from :func:`save_training_state`, ready to continue ``learn``."""
    from armrepro.rl.build import build_model, make_vec_env

    d = Path(directory)
    missing = [n for n in FILES if not (d / n).exists()]
    if missing:
        raise FileNotFoundError(f"checkpoint {d} is incomplete: missing {missing}")
    weights, buffer = load_torch(d / POLICY_FILE), load_npz(d / BUFFER_FILE)
    state = load_npz(d / TRAINING_STATE_FILE)
    model = build_model(cfg, make_vec_env(cfg), seed=int(cfg.seed), device=device)
    try:
        _load_torch_state(model, weights, get_device(device))
        for n in MODEL_FIELDS:
            setattr(model, n, state["model"][n])
        _load_buffer_state(model.replay_buffer, buffer)
        _load_env_state(model.get_env(), state["env"])
    except (KeyError, TypeError, ValueError, RuntimeError) as err:
        raise StateFileError(f"checkpoint {d} does not fit the run's config ({type(err).__name__}: {err})") from None
    rng = state["rng"]
    model.action_space._np_random = _generator(rng["action_space"])
    np.random.set_state(rng["numpy"])
    random.setstate(rng["python"])
    th.set_rng_state(rng["torch"])
    return model


# --- weights and optimizers ----------------------------------------------------------------
def _torch_state(model: Any) -> dict[str, Any]:
    from stable_baselines3.common.save_util import recursive_getattr

    state_dicts, variables = model._get_torch_save_params()
    return {"state_dicts": {n: recursive_getattr(model, n).state_dict() for n in state_dicts},
            "variables": {n: recursive_getattr(model, n) for n in variables}}


def _load_torch_state(model: Any, state: dict[str, Any], device: th.device) -> None:
    from stable_baselines3.common.save_util import recursive_getattr

    names, variables = model._get_torch_save_params()
    if sorted(state["state_dicts"]) != sorted(names) or sorted(state["variables"]) != sorted(variables):
        raise ValueError(f"it holds {sorted(state['state_dicts'])} + {sorted(state['variables'])}, the model "
                         f"needs {sorted(names)} + {sorted(variables)}")
    for n in names:
        obj = recursive_getattr(model, n)
        if isinstance(obj, th.nn.Module):
            obj.load_state_dict(state["state_dicts"][n], strict=True)
        else:
            obj.load_state_dict(state["state_dicts"][n])  # an optimizer
    for n, value in state["variables"].items():
        with th.no_grad():
            recursive_getattr(model, n).copy_(value.to(device))


# --- replay buffer -------------------------------------------------------------------------
def _is_array_field(v: Any) -> bool:
    return isinstance(v, np.ndarray) or (isinstance(v, dict) and bool(v)
                                         and all(isinstance(x, np.ndarray) for x in v.values()))


def _buffer_state(buf: Any) -> dict[str, Any]:
    out = {n: v for n, v in vars(buf).items() if _is_array_field(v)}
    out.update({n: getattr(buf, n) for n in BUFFER_SCALARS})
    return out


def _load_buffer_state(buf: Any, state: dict[str, Any]) -> None:
    expected = set(_buffer_state(buf))
    if set(state) != expected:
        raise ValueError(f"replay buffer fields {sorted(set(state) ^ expected)} differ")
    for n, v in state.items():
        _check_like(f"replay buffer {n}", getattr(buf, n), v)
        setattr(buf, n, v)


def _check_like(name: str, ref: Any, v: Any) -> None:
    """Arrays (and dicts of arrays) of a checkpoint must have the shapes and dtypes the config gives."""
    if isinstance(ref, dict):
        if not isinstance(v, dict) or list(v) != list(ref):
            raise ValueError(f"{name}: keys {list(v) if isinstance(v, dict) else type(v)} != {list(ref)}")
        for k in ref:
            _check_like(f"{name}[{k!r}]", ref[k], v[k])
    elif isinstance(ref, np.ndarray) and not (isinstance(v, np.ndarray) and v.shape == ref.shape
                                              and v.dtype == ref.dtype):
        got = (v.shape, v.dtype) if isinstance(v, np.ndarray) else type(v)
        raise ValueError(f"{name}: {got} != {(ref.shape, ref.dtype)}")


# --- training env --------------------------------------------------------------------------
def _env_state(vec_env: Any) -> dict[str, Any]:
    from stable_baselines3.common.monitor import Monitor

    envs = []
    for e in vec_env.envs:
        if not isinstance(e, Monitor):
            raise TypeError(f"expected a Monitor-wrapped env (rl.build.make_vec_env), got {type(e).__name__}")
        arm = e.env
        envs.append({"monitor": {n: getattr(e, n) for n in MONITOR_FIELDS},
                     "arm": {n: getattr(arm, n) for n in ARM_ENV_FIELDS},
                     "np_random": _generator_state(arm._np_random)})
    return {"vec_env": {n: getattr(vec_env, n) for n in VEC_ENV_FIELDS}, "envs": envs}


def _load_env_state(vec_env: Any, state: dict[str, Any]) -> None:
    if len(state["envs"]) != len(vec_env.envs):
        raise ValueError(f"{len(state['envs'])} envs saved, the model has {len(vec_env.envs)}")
    _set_fields(vec_env, state["vec_env"], "vec_env")
    for e, s in zip(vec_env.envs, state["envs"]):
        _set_fields(e, s["monitor"], "monitor")
        _set_fields(e.env, s["arm"], "arm env")
        e.env._np_random = _generator(s["np_random"])


def _set_fields(obj: Any, values: dict[str, Any], what: str) -> None:
    for n, v in values.items():
        if not hasattr(obj, n):
            raise ValueError(f"{what} has no attribute {n!r}")
        _check_like(f"{what} {n}", getattr(obj, n), v)
        setattr(obj, n, v)


# --- generators ----------------------------------------------------------------------------
def _generator_state(g: np.random.Generator | None) -> dict[str, Any] | None:
    return None if g is None else g.bit_generator.state


def _generator(state: dict[str, Any] | None) -> np.random.Generator | None:
    """A numpy Generator in bit-generator ``state`` (its ``bit_generator`` names the class)."""
    if state is None:
        return None
    name = state["bit_generator"]
    if name not in _BIT_GENERATORS:
        raise ValueError(f"unknown bit generator {name!r}")
    bg = _BIT_GENERATORS[name]()
    bg.state = state
    return np.random.Generator(bg)


_BIT_GENERATORS = {c.__name__: c for c in (np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937,
                                           np.random.Philox, np.random.SFC64)}


__all__ = ["ARM_ENV_FIELDS", "BUFFER_FILE", "FILES", "MODEL_FIELDS", "MONITOR_FIELDS", "POLICY_FILE",
           "TRAINING_STATE_FILE", "VEC_ENV_FIELDS", "load_training_state", "save_training_state"]
