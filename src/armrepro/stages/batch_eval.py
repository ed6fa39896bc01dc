"""Batched stage evaluation: the seeds of a condition as one stacked actor on the batched arm.

The evaluation stages group their runs by everything the evaluation env and the actor depend on
(:func:`group_key`: the env kwargs at the evaluated radius and the actor's architecture; in a study
that is the condition, all seeds together) and evaluate a group in one pass: one
:class:`armrepro.batched.envs.BatchedArmEnv` of K arms, one policy call per step for the K seeds.

:class:`ExactActors` holds the K actors stacked (:class:`armrepro.batched.nets.StackedActor`) and
computes each seed with ``F.linear`` on exactly the rows the per-run path gives SB3's actor, so
the actions, hence every reach, are bit-identical to the per-run path (SB3 ``predict``). Input
checks stay per run: a run whose inputs are bad is skipped (or stops the stage) before its group
is evaluated (:func:`map_groups`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch as th
from torch import nn

from armrepro.stages.inputs import note_skipped, split_bad, stop_on_bad_input
from armrepro.study.spec import RunSpec


def group_key(run: RunSpec, radius: float | None = None) -> str | None:
    """What a run's evaluation depends on besides its seed (env kwargs at ``radius`` [m], actor spec).

    None when the batched path cannot stack the run's actor (its algorithm has no batched actor, e.g. SAC):
    such a run is a group of its own, whose actions are its model's own ``predict`` (:class:`ExactActors`).
    """
    from armrepro.batched.nets import spec_from_config
    from armrepro.batched.update import SUPPORTED
    from armrepro.config import env_kwargs

    cfg = run.config
    if str(cfg.algo.name) not in SUPPORTED:
        return None
    kw = env_kwargs(cfg) if radius is None else env_kwargs(cfg, target_radius=radius)
    spec = spec_from_config(cfg)
    return repr((kw, spec.net_arch, spec.obs_clip, spec.obs_dim, spec.act_dim))


def group_runs(runs: Sequence[RunSpec], key: Callable[[RunSpec], str | None]) -> list[list[int]]:
    """Indices into ``runs`` grouped by ``key`` (groups in order of first appearance; None: alone)."""
    groups: dict[str, list[int]] = {}
    out: list[list[int]] = []
    for i, r in enumerate(runs):
        k = key(r)
        if k is None:
            out.append([i])
            continue
        if k not in groups:
            groups[k] = []
            out.append(groups[k])
        groups[k].append(i)
    return out


def _mu_linears(model: Any) -> list[nn.Linear]:
    return [m for m in model.actor.mu.modules() if isinstance(m, nn.Linear)]


class ExactActors:
    """K SB3 actors stacked; each seed's actions bit-identical to its model's ``predict(deterministic=True)``.

    An algorithm without a batched actor (not a ``batched`` row of ``armrepro.algorithms``, e.g. SAC)
    is not stacked: each seed's actions are its model's own ``predict`` on the same rows, which is
    the per-run path itself.
    """

    def __init__(self, models: Sequence[Any], cfg: Any) -> None:
        from armrepro.batched.nets import StackedActor, spec_from_config
        from armrepro.batched.update import SUPPORTED

        if not models:
            raise ValueError("ExactActors needs at least one model")
        self.n_seeds = len(models)
        self.models: list[Any] | None = None
        if str(cfg.algo.name) not in SUPPORTED:
            self.models, self.actor, self.clip = list(models), None, None
            return
        self.actor = StackedActor(self.n_seeds, spec_from_config(cfg)).requires_grad_(False)
        for k, m in enumerate(models):
            theirs = _mu_linears(m)
            if len(theirs) != len(self.actor.layers):
                raise ValueError(f"seed {k}: the SB3 actor has {len(theirs)} linear layers, the config "
                                 f"{len(self.actor.layers)} (net_arch mismatch)")
            for ours, lin in zip(self.actor.layers, theirs):
                if tuple(lin.weight.shape) != tuple(ours.weight.shape[1:]):
                    raise ValueError(f"seed {k}: actor layer shape {tuple(lin.weight.shape)} is not the "
                                     f"config's {tuple(ours.weight.shape[1:])}")
                ours.weight[k].copy_(lin.weight)
                ours.bias[k, 0].copy_(lin.bias)
        self.clip = self.actor.spec.obs_clip
        # per seed, per layer: (weight (out, in), bias (out,)) views of the stacked parameters
        self._w = [[(lin.weight[k], lin.bias[k, 0]) for lin in self.actor.layers] for k in range(self.n_seeds)]

    @th.no_grad()
    def seed_actions(self, k: int, flat: np.ndarray) -> np.ndarray:
        """Env actions (n, 6) in [0, 1] (float32) of seed ``k`` for flat observations (n, 8), as SB3 computes them.

        SB3's actor sees the same (n, 8) float32 matrix (CombinedExtractor order, clipped if the
        config clips) and applies Linear/ReLU ... Linear/Tanh; ``predict`` then unscales to [0, 1].
        """
        from armrepro.batched.nets import unscale_action

        if self.models is not None:  # SB3's predict on the Dict observation these rows flatten
            from armrepro.task.observation import OBS_SLICES

            obs = {key: np.ascontiguousarray(flat[:, part], dtype=np.float32) for key, part in OBS_SLICES.items()}
            return self.models[k].predict(obs, deterministic=True)[0]
        h = th.as_tensor(np.ascontiguousarray(flat, dtype=np.float32))
        if self.clip is not None:
            h = h.clamp(-self.clip, self.clip)
        layers = self._w[k]
        for i, (w, b) in enumerate(layers):
            h = th.nn.functional.linear(h, w, b)
            h = th.relu(h) if i < len(layers) - 1 else th.tanh(h)
        return unscale_action(h.numpy())

    def __call__(self, flat: np.ndarray) -> np.ndarray:
        """Env actions (K, 6) for one flat observation (K, 8) per seed (the ``run_reaches_batched`` policy)."""
        return np.concatenate([self.seed_actions(k, flat[k:k + 1]) for k in range(self.n_seeds)])


def map_groups(stage: str, fn: Callable[[Any], list[dict[str, Any]]], items: Sequence[Any], n_runs: int,
               jobs: int, order: Sequence[Sequence[int]]) -> tuple[list[dict[str, Any]], list[dict[str, str]]]:
    """:func:`armrepro.stages.inputs.map_checked` over groups: ``fn(item)`` gives one result per run of
    its group (``order[g]``: those runs' indices among the ``n_runs``); (results of the runs used, in
    run order, ``bad_inputs`` of the runs skipped).

    Exits naming the run and the file at the first bad input ``fn`` raises; exits too when every
    run was skipped.
    """
    from armrepro.stages.common import map_runs

    with stop_on_bad_input(stage):
        per_group = map_runs(fn, items, jobs, stage)
    results: list[dict[str, Any] | None] = [None] * n_runs
    for idx, res in zip(order, per_group, strict=True):
        if len(idx) != len(res):
            raise RuntimeError(f"{stage}: a group of {len(idx)} runs gave {len(res)} results")
        for i, r in zip(idx, res):
            results[i] = r
    if any(r is None for r in results):
        raise RuntimeError(f"{stage}: some runs were in no group")
    good, bad = split_bad([r for r in results if r is not None])
    note_skipped(stage, bad)
    if n_runs and not good:
        sys.exit(f"{stage}: every run was skipped for an unreadable input; nothing to compute on")
    return good, bad


__all__ = ["ExactActors", "group_key", "group_runs", "map_groups"]
