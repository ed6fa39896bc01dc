"""Config -> SB3 model (docs/algorithms.md), and loading a saved model's weights (never its pickles).

Mapping of :class:`armrepro.config.Config`:

* ``algo.name`` -> the registry row's class in ``armrepro.rl.algos`` (:class:`SB2DDPG`, :class:`SB2TD3`, ...);
  every value is passed explicitly (SB3's defaults differ, docs/algorithms.md): the fields every algorithm
  has, the optional fields the row names (``sb3_kwargs``) and the algorithm's own ``algo.kwargs``.
  ``train_freq`` is in env steps. Adam with beta (0.9, 0.999), eps 1e-8 (SB2 MpiAdam / tf Adam) is set explicitly.
* ``algo.net_arch`` (ReLU) for actor and critics, ``algo.n_critics``, no shared features extractor.
* ``algo.fidelity``: ``obs_clip`` -> :class:`ClippedCombinedExtractor`; ``tf_init`` -> :func:`tf_init`
  (output kernels U(+-3e-3) where the row says ``tf_output_init``: DDPG); ``critic_action_after_first_layer``
  -> :func:`critic_layout_policy` (DDPG, TD3: :class:`SB2DDPGPolicy`).
* Buffer size: ``her.buffer_size`` if set, else ``algo.buffer_size``. The shipped ``her/true.yaml``
  sets 10 000 = 50 000 / (1 + 4), SB2 HER's real-transition capacity (its 50 000 entries also hold
  the 4 virtual copies); ``her/false.yaml`` leaves it null -> 50 000 real transitions.
* ``her.enabled``: :class:`SB2HerReplayBuffer` (``sb2_compat``) or :class:`PenaltyHerReplayBuffer`
  with ``n_sampled_goal``, ``goal_selection_strategy``, ``copy_info_dict``, ``relabel_penalty``;
  otherwise SB3's ``DictReplayBuffer``. ``her.handle_timeout_termination`` is used in both cases
  (false = SB2: every reach end is terminal).

Threads: :func:`build_model` calls ``torch.set_num_threads(cfg.torch_threads)`` (process-wide) before
building, so every run trains with the same thread count (results depend on it, docs/algorithms.md).

Loading: :func:`load_model` rebuilds the model from the config and reads only the weights of a
``model.zip`` (``torch.load(weights_only=True)``); SB3's own ``load`` is never called, since it
cloudpickles the zip's ``data`` entry, which runs whatever code the file holds.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from torch import nn

from armrepro.algorithms import get as get_algorithm
from armrepro.config import Config, env_kwargs
from armrepro.storage.model_zip import COUNTERS, POLICY_ENTRY, ControllerLoadError, read_model_zip
from armrepro.rl.algos import sb3_class
from armrepro.rl.her import PenaltyHerReplayBuffer, SB2HerReplayBuffer
from armrepro.rl.policies import TF_OUTPUT_INIT, ClippedCombinedExtractor, critic_layout_policy, tf_init

ADAM_KWARGS: dict[str, Any] = {"betas": (0.9, 0.999), "eps": 1e-8}  # SB2 MpiAdam / tf.train.AdamOptimizer


def action_noise(std: float, n_actions: int = 6) -> Any:
    """SB3 ``NormalActionNoise(0, std)`` on the [-1, 1] action (stateless: draws from ``np.random``), or None for 0."""
    if std <= 0.0:
        return None
    from stable_baselines3.common.noise import NormalActionNoise

    return NormalActionNoise(mean=np.zeros(n_actions), sigma=np.full(n_actions, float(std)))


def model_kwargs(cfg: Config) -> dict[str, Any]:
    """Keyword arguments of the SB3 algorithm class for ``cfg`` (without env, seed and device)."""
    a, h = cfg.algo, cfg.her
    policy_kwargs: dict[str, Any] = {
        "net_arch": list(a.net_arch),
        "activation_fn": nn.ReLU,
        "n_critics": int(a.n_critics),
        "share_features_extractor": False,
        "optimizer_class": th.optim.Adam,
        "optimizer_kwargs": dict(ADAM_KWARGS),
    }
    if a.fidelity.obs_clip is not None:
        policy_kwargs["features_extractor_class"] = ClippedCombinedExtractor
        policy_kwargs["features_extractor_kwargs"] = {"clip": float(a.fidelity.obs_clip)}

    replay_buffer_kwargs: dict[str, Any] = {"handle_timeout_termination": bool(h.handle_timeout_termination)}
    replay_buffer_class: type | None = None
    if h.enabled:
        replay_buffer_class = SB2HerReplayBuffer if h.sb2_compat else PenaltyHerReplayBuffer
        replay_buffer_kwargs.update(
            n_sampled_goal=int(h.n_sampled_goal),
            goal_selection_strategy=str(h.goal_selection_strategy),
            copy_info_dict=bool(h.copy_info_dict),
            relabel_penalty=bool(h.relabel_penalty),
        )

    cls = sb3_class(str(a.name))
    kw: dict[str, Any] = {
        "policy": critic_layout_policy(cls) if a.fidelity.critic_action_after_first_layer else "MultiInputPolicy",
        "learning_rate": float(a.learning_rate),
        "buffer_size": int(h.buffer_size if h.buffer_size is not None else a.buffer_size),
        "learning_starts": int(a.learning_starts),
        "batch_size": int(a.batch_size),
        "tau": float(a.tau),
        "gamma": float(a.gamma),
        "train_freq": (int(a.train_freq), "step"),
        "gradient_steps": int(a.gradient_steps),
        "action_noise": action_noise(float(a.action_noise_std)),
        "replay_buffer_class": replay_buffer_class,
        "replay_buffer_kwargs": replay_buffer_kwargs,
        "optimize_memory_usage": False,
        "policy_kwargs": policy_kwargs,
        "random_exploration": float(a.random_exploration),
        "actor_lr": a.actor_lr,
        "critic_lr": a.critic_lr,
        "verbose": 0,
    }
    # the algorithm's own keyword arguments (registry): the optional fields its row names, then its
    # algo.kwargs; SB3's DDPG fixes policy_delay=1 and zero target noise itself (checked by config.validate)
    row = get_algorithm(str(a.name))
    for name in row.sb3_kwargs:
        kw[name] = getattr(a, name)
    kw.update(a.kwargs)
    return kw


def build_model(cfg: Config, env: gym.Env | VecEnv, seed: int, device: str = "cpu") -> Any:
    """Build the (untrained) SB3 model for ``cfg`` on ``env``, seeded with ``seed`` (the registry row's class)."""
    th.set_num_threads(int(cfg.torch_threads))
    _check_first_episode_ends(cfg, env)
    cls = sb3_class(str(cfg.algo.name))
    model = cls(env=env, seed=int(seed), device=device, **model_kwargs(cfg))
    if cfg.algo.fidelity.tf_init:
        row = get_algorithm(str(cfg.algo.name))
        tf_init(model, output_uniform=TF_OUTPUT_INIT if row.tf_output_init else None)
    return model


def _check_first_episode_ends(cfg: Config, env: gym.Env | VecEnv) -> None:
    """HER samples only finished reaches: the first reach must end before the first training phase."""
    if not cfg.her.enabled:
        return
    if isinstance(env, VecEnv):
        n_steps = env.get_attr("n_steps", indices=[0])[0] if env.has_attr("n_steps") else None
    else:
        n_steps = getattr(env.unwrapped, "n_steps", None)
    a = cfg.algo
    # SB3 trains after a rollout once num_timesteps > learning_starts
    first_train = a.train_freq * (a.learning_starts // a.train_freq + 1)
    if n_steps is not None and int(n_steps) > first_train:
        raise ValueError(
            f"config key 'env.timeout': a reach of {n_steps} steps does not end before the first training "
            f"phase at step {first_train} (algo.train_freq={a.train_freq}, algo.learning_starts="
            f"{a.learning_starts}); HER cannot sample before the first reach ends"
        )


def make_vec_env(cfg: Config) -> DummyVecEnv:
    """The training env: one ``Monitor``-wrapped ``ArmReachEnv(**env_kwargs(cfg))`` in a ``DummyVecEnv``.

    ``Monitor`` feeds SB3's episode/success statistics; a single in-process env keeps runs
    deterministic and is safe inside joblib/submitit workers (no subprocesses).
    """
    from armrepro.task import ArmReachEnv

    kwargs = env_kwargs(cfg)
    return DummyVecEnv([lambda: Monitor(ArmReachEnv(**kwargs))])


def load_model(path: str | Path, env: gym.Env | VecEnv, cfg: Config, device: str = "cpu") -> Any:
    """The model of ``cfg`` (:func:`build_model` on ``env``) with the weights of ``model.zip`` at ``path``.

    Never unpickles: only the policy weights (strictly: every tensor, the config's shapes) and
    the plain counters of :func:`read_model_zip` are taken from the file; everything else comes
    from ``cfg``. ``env`` is required: HER computes relabelled rewards with it. The process's
    global RNG states and torch thread count are left as they were. The replay buffer and the
    optimizer states are not part of ``model.zip`` (training checkpoints: :mod:`armrepro.rl.checkpoint`).
    """
    if not isinstance(cfg, Config):
        raise TypeError(f"load_model needs the run's Config (the model is rebuilt from it and only the "
                        f"weights are read), got {type(cfg).__name__}")
    state, counters = read_model_zip(path)
    with _kept_global_state():
        model = build_model(cfg, env, seed=int(cfg.seed), device=device)
    try:
        model.policy.load_state_dict(state, strict=True)
    except RuntimeError as err:
        raise ControllerLoadError(f"{path}: its weights do not fit the config ({cfg.algo.name}, net_arch "
                                  f"{list(cfg.algo.net_arch)}): {str(err).splitlines()[0]}") from None
    for n, v in counters.items():
        setattr(model, n, v)
    return model


@contextmanager
def _kept_global_state() -> Iterator[None]:
    """Restore numpy's, python's and torch's global RNGs and torch's thread count on exit."""
    rng = (np.random.get_state(), random.getstate(), th.get_rng_state())
    threads = th.get_num_threads()
    try:
        yield
    finally:
        np.random.set_state(rng[0])
        random.setstate(rng[1])
        th.set_rng_state(rng[2])
        th.set_num_threads(threads)


__all__ = ["ADAM_KWARGS", "COUNTERS", "POLICY_ENTRY", "ControllerLoadError", "build_model", "load_model",
           "make_vec_env", "model_kwargs", "read_model_zip"]
