"""One finished DDPG-HER run directory of either backend as plain arrays: weights and buffer, never unpickled.

* ``backend=sb3``: ``final_state/policy.pt`` (``torch.load(weights_only=True)``), ``replay_buffer.npz`` and
  ``training_state.npz`` (``allow_pickle=False``), written by :mod:`armrepro.rl.checkpoint`;
* ``backend=batched``: ``final_state/seed_state.pt`` (:meth:`armrepro.batched.trainer.BatchedTrainer.seed_state`).

Both hold the final actor and critic and the replay buffer: the last ``her.buffer_size`` real transitions
(10 000 on the paper profile, the last 10 % of its 100 000 steps), not the whole training history.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from armrepro.config import Config
from armrepro.diagnosis.numerics import Layer, Nets
from armrepro.runs.done_record import read_done

SB3_FILES = ("policy.pt", "replay_buffer.npz", "training_state.npz")  # = armrepro.rl.checkpoint.FILES
BATCHED_FILE = "seed_state.pt"  # = armrepro.batched.trainer.CHECKPOINT_FILE
FINAL_STATE = "final_state"
OBS_KEYS = ("achieved_goal", "desired_goal", "observation")  # SB3's CombinedExtractor order (sorted keys)


class DiagnosisInputError(ValueError):
    """A directory that is not a finished DDPG-HER run with a readable ``final_state/``; one-line message."""


@dataclass(frozen=True)
class RunData:
    """A run's config, outcome and end-of-training state (buffer rows in chronological order)."""

    run_dir: Path
    cfg: Config
    backend: str
    seed: int
    trained: bool  # the run's final evaluation has a success (done.json; the project's Table I rule)
    final_success: float  # [-] of the final evaluation's reaches
    curve: pd.DataFrame  # learning_curve.csv
    done: Mapping[str, Any]  # the run's done.json record (armrepro.runs.done_record.DoneRecord)
    nets: Nets
    obs: np.ndarray  # (N, 8) flat observations [rad, rad/s] (achieved, desired, q, dq)
    next_obs: np.ndarray  # (N, 8)
    act: np.ndarray  # (N, 6) actions in [-1, 1]
    rew: np.ndarray  # (N,) real rewards [-]
    episodes: list[np.ndarray]  # positions (into the arrays above) of each finished episode
    first_step: int  # training step of the oldest stored transition
    num_timesteps: int  # training steps at the end
    arm_state: np.ndarray  # (10,) training arm's final state [rad, rad/s, -]


def _fail(path: Path, why: str) -> DiagnosisInputError:
    return DiagnosisInputError(f"{path}: {why}")


def _layers(sd: dict[str, Any], names: list[str]) -> list[Layer]:
    out = []
    for n in names:
        w = np.asarray(sd[f"{n}.weight"], dtype=np.float32)
        b = np.asarray(sd[f"{n}.bias"], dtype=np.float32).reshape(-1)
        out.append((w, b))
    return out


def _numbered(sd: dict[str, Any], prefix: str) -> list[str]:
    idx = sorted({int(k[len(prefix):].split(".")[0]) for k in sd if k.startswith(prefix) and k.endswith(".weight")})
    return [f"{prefix}{i}" for i in idx]


def _nets_sb3(sd: dict[str, Any], cfg: Config) -> Nets:
    after = "critic.qf0.head.0.weight" in sd
    critic = (["critic.qf0.head.0"] + _numbered(sd, "critic.qf0.tail.")) if after else _numbered(sd, "critic.qf0.")
    return Nets(_layers(sd, _numbered(sd, "actor.mu.")), _layers(sd, critic), after, cfg.algo.fidelity.obs_clip)


def _nets_batched(sd: dict[str, Any], cfg: Config) -> Nets:
    actor = _numbered(sd, "actor.layers.")
    critic = _numbered(sd, "critic.q_networks.0.layers.")
    after = bool(cfg.algo.fidelity.critic_action_after_first_layer)
    return Nets(_layers(sd, actor), _layers(sd, critic), after, cfg.algo.fidelity.obs_clip)


def _flat(d: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(d[k], dtype=np.float32)[:, 0] for k in OBS_KEYS], axis=1)


def _sb3_state(fs: Path, cfg: Config) -> tuple[Nets, dict[str, Any], np.ndarray]:
    from armrepro.storage.plainstate import load_npz, load_torch

    weights = load_torch(fs / "policy.pt")
    nets = _nets_sb3(weights["state_dicts"]["policy"], cfg)
    b = load_npz(fs / "replay_buffer.npz")
    state = load_npz(fs / "training_state.npz")
    buf = {"obs": _flat(b["observations"]), "next_obs": _flat(b["next_observations"]),
           "act": np.asarray(b["actions"], dtype=np.float32)[:, 0], "rew": np.asarray(b["rewards"])[:, 0],
           "ep_start": np.asarray(b["ep_start"])[:, 0], "ep_length": np.asarray(b["ep_length"])[:, 0],
           "pos": int(b["pos"]), "full": bool(b["full"]), "num_timesteps": int(state["model"]["num_timesteps"])}
    x = np.asarray(state["env"]["envs"][0]["arm"]["_x"], dtype=np.float64)[0]
    return nets, buf, x


def _batched_state(fs: Path, cfg: Config) -> tuple[Nets, dict[str, Any], np.ndarray]:
    from armrepro.storage.plainstate import load_torch

    s = load_torch(fs / BATCHED_FILE)
    nets = _nets_batched({k: np.asarray(v) for k, v in s["policy"].items()}, cfg)
    b = s["buffer"]
    buf = {"obs": np.asarray(b["obs"], np.float32), "next_obs": np.asarray(b["next_obs"], np.float32),
           "act": np.asarray(b["act"], np.float32), "rew": np.asarray(b["rew"]),
           "ep_start": np.asarray(b["ep_start"]), "ep_length": np.asarray(b["ep_length"]),
           "pos": int(b["pos"]), "full": bool(b["full"]), "num_timesteps": int(s["num_timesteps"])}
    return nets, buf, np.asarray(s["env"]["x"], dtype=np.float64)


def load_run(run_dir: str | Path) -> RunData:
    """The :class:`RunData` of a finished DDPG-HER run directory; :class:`DiagnosisInputError` naming what is wrong."""
    from armrepro.diagnosis.numerics import chronological, episodes
    from armrepro.storage.plainstate import StateFileError

    d = Path(run_dir)
    if not d.is_dir():
        raise _fail(d, "not a directory")
    for name in ("config.yaml", "done.json", "learning_curve.csv"):
        if not (d / name).is_file():
            raise _fail(d, f"no {name}: not a finished training run")
    try:
        from armrepro.runs.controller import load_run_config

        cfg = load_run_config(d)
    except (ValueError, OSError) as err:
        raise _fail(d, f"unreadable config.yaml ({str(err).splitlines()[0]})") from None
    if str(cfg.algo.name) != "ddpg" or not cfg.her.enabled:
        raise _fail(d, f"not a DDPG-HER run (algo={cfg.algo.name}, her={cfg.her.enabled})")
    fs = d / FINAL_STATE
    backend = str(cfg.backend)
    need = (BATCHED_FILE,) if backend == "batched" else SB3_FILES
    missing = [n for n in need if not (fs / n).is_file()]
    if missing:
        raise _fail(d, f"no {FINAL_STATE}/{missing[0]} ({backend} backend): its end-of-training state was "
                       "not kept or was deleted")
    try:
        done = read_done(d / "done.json")  # checked: BadDoneFile (a ValueError) names the file
        curve = pd.read_csv(d / "learning_curve.csv")
        nets, buf, x = (_batched_state if backend == "batched" else _sb3_state)(fs, cfg)
    except (StateFileError, OSError, KeyError, ValueError, TypeError, IndexError) as err:
        raise _fail(d, f"unreadable run files ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})"
                    ) from None
    if curve.empty or "fraction_success" not in curve:
        raise _fail(d, "learning_curve.csv has no evaluations")
    n = len(buf["act"])
    order = chronological(n, buf["pos"], buf["full"])
    eps = episodes(buf["ep_start"], buf["ep_length"], order)
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(len(order))
    eps = [rank[e] for e in eps]  # positions into the chronological arrays
    stored = len(order)
    return RunData(
        run_dir=d, cfg=cfg, backend=backend, seed=int(cfg.seed),
        trained=bool(float(curve["fraction_success"].iloc[-1]) > 0.0),
        final_success=float(curve["fraction_success"].iloc[-1]), curve=curve, done=done, nets=nets,
        obs=buf["obs"][order], next_obs=buf["next_obs"][order], act=buf["act"][order], rew=buf["rew"][order],
        episodes=eps, first_step=buf["num_timesteps"] - stored, num_timesteps=buf["num_timesteps"], arm_state=x,
    )


__all__ = ["BATCHED_FILE", "SB3_FILES", "DiagnosisInputError", "RunData", "load_run"]
