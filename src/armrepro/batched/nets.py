"""Stacked networks for K seeds: one ``torch.baddbmm`` per layer computes all K seeds at once.

Every parameter has a leading seed axis K. A layer's weight is stored as (K, out, in) -- seed k's
slice is exactly the ``nn.Linear.weight`` of an SB3 network -- and applied through its transposed
view, so ``baddbmm(bias, x, W^T)`` on (K, B, in) inputs gives what ``F.linear`` gives per seed.

Network inputs are the flattened goal observation in SB3 ``CombinedExtractor`` order (the Dict keys
sorted): ``[achieved_goal(2), desired_goal(2), observation(4)]`` (:data:`OBS_KEYS`, from
``armrepro.task.observation``), optionally
clipped to [-obs_clip, obs_clip] at the input of every network (SB2 DDPG ``observation_range``).

* :class:`StackedActor`: obs -> ReLU MLP -> tanh, actions in [-1, 1] (env actions via
  :func:`unscale_action`: low + (a + 1)/2 (high - low), [0, 1] for the muscles).
* :class:`StackedCritic`: ``n_critics`` Q nets, either input-concat (TD3, SB3) or the SB2 DDPG
  layout (the action joins after the first hidden layer).
* :class:`StackedPolicy`: actor, critic and their targets; :meth:`StackedPolicy.init_weights`
  draws every seed's weights from that seed's own ``torch.Generator`` (TF init: glorot-uniform
  kernels, zero biases, DDPG output kernels U(+-3e-3); or torch's default ``nn.Linear`` init).
* :func:`to_sb3`: copy one seed's weights into an SB3 model built by
  :func:`armrepro.rl.build.build_model` (so a seed saves as a normal ``model.zip``).
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from torch import nn

from armrepro.algorithms import get as get_algorithm
from armrepro.config import Config
from armrepro.rl.policies import TF_OUTPUT_INIT
from armrepro.task.observation import ACT_DIM, OBS_DIM, OBS_KEYS, OBS_SLICES  # the layout's one home

AG, DG = OBS_SLICES["achieved_goal"], OBS_SLICES["desired_goal"]  # achieved / desired goal columns of a flat observation
ACT_LOW = np.zeros(ACT_DIM, dtype=np.float32)
ACT_HIGH = np.ones(ACT_DIM, dtype=np.float32)


def scale_action(action: np.ndarray) -> np.ndarray:
    """Env action in [low, high] -> [-1, 1] (SB3 ``BasePolicy.scale_action``, float32)."""
    return 2.0 * ((action - ACT_LOW) / (ACT_HIGH - ACT_LOW)) - 1.0


def unscale_action(scaled: np.ndarray) -> np.ndarray:
    """[-1, 1] -> env action in [low, high] (SB3 ``BasePolicy.unscale_action``, float32)."""
    return ACT_LOW + (0.5 * (scaled + 1.0) * (ACT_HIGH - ACT_LOW))


@dataclass(frozen=True)
class NetSpec:
    """Architecture of one seed's actor and critics."""

    net_arch: tuple[int, ...] = (64, 64)
    n_critics: int = 2
    action_after_first_layer: bool = False  # SB2 DDPG critic layout
    obs_clip: float | None = None  # SB2 DDPG observation_range
    tf_init: bool = True
    output_uniform: float | None = None  # DDPG: 3e-3 (only with tf_init)
    obs_dim: int = OBS_DIM
    act_dim: int = ACT_DIM


def spec_from_config(cfg: Config) -> NetSpec:
    """The :class:`NetSpec` that :func:`armrepro.rl.build.build_model` builds for ``cfg``."""
    from armrepro.batched.update import require_supported

    a = cfg.algo
    require_supported(a.name)
    f = a.fidelity
    return NetSpec(
        net_arch=tuple(int(n) for n in a.net_arch),
        n_critics=int(a.n_critics),
        action_after_first_layer=bool(f.critic_action_after_first_layer),
        obs_clip=None if f.obs_clip is None else float(f.obs_clip),
        tf_init=bool(f.tf_init),
        output_uniform=TF_OUTPUT_INIT if (f.tf_init and get_algorithm(str(a.name)).tf_output_init) else None,
    )


class StackedLinear(nn.Module):
    """K independent ``nn.Linear(in, out)``: weight (K, out, in), bias (K, 1, out)."""

    def __init__(self, n_seeds: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.in_features, self.out_features = int(in_features), int(out_features)
        self.weight = nn.Parameter(th.zeros(n_seeds, out_features, in_features))
        self.bias = nn.Parameter(th.zeros(n_seeds, 1, out_features))

    def forward(self, x: th.Tensor) -> th.Tensor:
        """(K, B, in) -> (K, B, out); seed k's rows depend on seed k alone, whatever K is."""
        if x.shape[0] == 1:
            # torch gives a batch of one matrix to another kernel (addmm/gemv), which rounds
            # differently from the batched one (e.g. the 64 -> 1 critic output layer): a seed trained
            # alone would then differ from the same seed trained beside others. So K = 1 is computed
            # as a batch of two copies and the first kept; the copy's gradient is exactly zero.
            y = th.baddbmm(self.bias.repeat(2, 1, 1), x.repeat(2, 1, 1),
                           self.weight.repeat(2, 1, 1).transpose(1, 2))
            return y[:1]
        return th.baddbmm(self.bias, x, self.weight.transpose(1, 2))

    def init_seed(self, k: int, gen: th.Generator, tf: bool, uniform: float | None = None) -> None:
        """Draw seed ``k``'s weights from ``gen``: glorot/U(+-uniform) + zero bias (tf) or torch default."""
        with th.no_grad():
            w, b = self.weight[k], self.bias[k]
            if tf:
                bound = uniform if uniform is not None else math.sqrt(6.0 / (self.in_features + self.out_features))
                w.uniform_(-bound, bound, generator=gen)
                b.zero_()
            else:  # nn.Linear.reset_parameters: kaiming_uniform(a=sqrt(5)) = U(+-1/sqrt(fan_in)), same for bias
                bound = 1.0 / math.sqrt(self.in_features)
                w.uniform_(-bound, bound, generator=gen)
                b.uniform_(-bound, bound, generator=gen)


def _clip(x: th.Tensor, clip: float | None) -> th.Tensor:
    return x if clip is None else x.clamp(-clip, clip)


def _init_layers(layers: nn.ModuleList, spec: NetSpec, k: int, gen: th.Generator) -> None:
    """Seed ``k`` of every layer from ``gen`` in order; the output layer gets ``spec.output_uniform``."""
    for i, lin in enumerate(layers):
        last = i == len(layers) - 1
        lin.init_seed(k, gen, spec.tf_init, spec.output_uniform if last else None)


class StackedActor(nn.Module):
    """K deterministic actors: obs (K, B, 8) -> tanh actions (K, B, 6) in [-1, 1]."""

    def __init__(self, n_seeds: int, spec: NetSpec) -> None:
        super().__init__()
        self.spec = spec
        sizes = [spec.obs_dim, *spec.net_arch, spec.act_dim]
        self.layers = nn.ModuleList(StackedLinear(n_seeds, i, o) for i, o in itertools.pairwise(sizes))

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """Actions in [-1, 1]."""
        h = _clip(obs, self.spec.obs_clip)
        for lin in self.layers[:-1]:
            h = th.relu_(lin(h))
        return th.tanh(self.layers[-1](h))

    def forward_per_seed(self, obs: th.Tensor) -> th.Tensor:
        """:meth:`forward` computed seed by seed with ``F.linear``: bit-identical to SB3's ``Actor``."""
        out = []
        for k in range(obs.shape[0]):
            h = _clip(obs[k], self.spec.obs_clip)
            for i, lin in enumerate(self.layers):
                h = th.nn.functional.linear(h, lin.weight[k], lin.bias[k, 0])
                h = th.relu(h) if i < len(self.layers) - 1 else th.tanh(h)
            out.append(h)
        return th.stack(out)

    def init_seed(self, k: int, gen: th.Generator) -> None:
        """Initialise seed ``k`` from ``gen`` (layers in order, output layer last)."""
        _init_layers(self.layers, self.spec, k, gen)


class StackedQ(nn.Module):
    """K copies of one Q net; input-concat or SB2 DDPG layout (action after the first hidden layer)."""

    def __init__(self, n_seeds: int, spec: NetSpec) -> None:
        super().__init__()
        self.spec = spec
        arch = list(spec.net_arch)
        if spec.action_after_first_layer:
            sizes = [spec.obs_dim, *arch, 1]
            ins = [sizes[0], sizes[1] + spec.act_dim, *sizes[2:-1]]
        else:
            sizes = [spec.obs_dim + spec.act_dim, *arch, 1]
            ins = sizes[:-1]
        self.layers = nn.ModuleList(StackedLinear(n_seeds, i, o) for i, o in zip(ins, sizes[1:]))

    def forward(self, obs: th.Tensor, act: th.Tensor) -> th.Tensor:
        """Q(s, a) of shape (K, B, 1); ``obs`` is already clipped."""
        if self.spec.action_after_first_layer:
            h = th.cat([th.relu_(self.layers[0](obs)), act], dim=2)
            rest = self.layers[1:]
        else:
            h = th.cat([obs, act], dim=2)
            rest = self.layers
        for lin in rest[:-1]:
            h = th.relu_(lin(h))
        return rest[-1](h)

    def init_seed(self, k: int, gen: th.Generator) -> None:
        """Initialise seed ``k`` from ``gen`` (layers in order, output layer last)."""
        _init_layers(self.layers, self.spec, k, gen)


class StackedCritic(nn.Module):
    """``n_critics`` stacked Q nets (qf0, qf1, ...), each over all K seeds."""

    def __init__(self, n_seeds: int, spec: NetSpec) -> None:
        super().__init__()
        self.spec = spec
        self.q_networks = nn.ModuleList(StackedQ(n_seeds, spec) for _ in range(spec.n_critics))

    def forward(self, obs: th.Tensor, act: th.Tensor) -> list[th.Tensor]:
        """Every Q estimate, each (K, B, 1)."""
        x = _clip(obs, self.spec.obs_clip)
        return [q(x, act) for q in self.q_networks]

    def q1(self, obs: th.Tensor, act: th.Tensor) -> th.Tensor:
        """First Q estimate only (the actor loss)."""
        return self.q_networks[0](_clip(obs, self.spec.obs_clip), act)

    def init_seed(self, k: int, gen: th.Generator) -> None:
        """Initialise seed ``k`` from ``gen``: qf0, then qf1, ..."""
        for q in self.q_networks:
            q.init_seed(k, gen)


#: a flat buffer's length is rounded up to a multiple of this: vectorised element-wise kernels
#: (the fused Adam step) then have no scalar remainder loop, which rounds differently from the
#: vector lanes, so an element's result does not depend on where it lies, hence not on K.
FLAT_ALIGN = 64


def flatten_parameters(module: nn.Module) -> th.Tensor:
    """Re-point every parameter of ``module`` into one contiguous buffer (returned; same order).

    The parameters stay separate leaf tensors (views of the buffer), so the model is unchanged;
    an optimiser or a polyak step on the buffer then costs a few large element-wise operations
    instead of a few per parameter. The buffer ends in zeros up to a multiple of :data:`FLAT_ALIGN`.
    """
    params = list(module.parameters())
    n_total = sum(p.numel() for p in params)
    flat = th.zeros(-(-n_total // FLAT_ALIGN) * FLAT_ALIGN)
    offset = 0
    with th.no_grad():
        for p in params:
            n = p.numel()
            view = flat[offset:offset + n].view_as(p)
            view.copy_(p)
            p.data = view
            offset += n
    return flat


class StackedPolicy(nn.Module):
    """Actor, critic and their targets for K seeds; each network's parameters share one flat buffer."""

    def __init__(self, n_seeds: int, spec: NetSpec) -> None:
        super().__init__()
        self.n_seeds, self.spec = int(n_seeds), spec
        self.actor = StackedActor(n_seeds, spec)
        self.critic = StackedCritic(n_seeds, spec)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.flat = {name: flatten_parameters(getattr(self, name))
                     for name in ("actor", "critic", "actor_target", "critic_target")}

    def init_weights(self, gens: Sequence[th.Generator]) -> None:
        """Seed k: actor then critic from ``gens[k]``; targets = copies of the online nets."""
        if len(gens) != self.n_seeds:
            raise ValueError(f"need {self.n_seeds} generators, got {len(gens)}")
        for k, g in enumerate(gens):
            self.actor.init_seed(k, g)
            self.critic.init_seed(k, g)
        self.sync_targets()

    def sync_targets(self) -> None:
        """Copy the online networks into the targets."""
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())

    @th.no_grad()
    def predict(self, obs: np.ndarray, exact: bool = False) -> np.ndarray:
        """Deterministic actions [-1, 1] (float32 numpy) for flat obs (K, B, 8).

        ``exact``: seed by seed with ``F.linear``, bit-identical to the SB3 model of :func:`to_sb3`
        (the batched ``baddbmm`` differs from it by float32 rounding).
        """
        x = th.as_tensor(np.ascontiguousarray(obs), dtype=th.float32)
        return (self.actor.forward_per_seed(x) if exact else self.actor(x)).numpy()


# --- SB3 weight transfer ---------------------------------------------------------------------
def _sb3_linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def _pairs(policy: StackedPolicy, sb3_model: Any) -> list[tuple[StackedLinear, nn.Linear]]:
    """(stacked layer, SB3 layer) for actor, critic, actor_target, critic_target, in layer order."""
    pairs: list[tuple[StackedLinear, nn.Linear]] = []
    for ours, theirs in ((policy.actor, sb3_model.actor.mu), (policy.actor_target, sb3_model.actor_target.mu)):
        pairs += list(zip(ours.layers, _sb3_linears(theirs), strict=True))
    for ours_c, theirs_c in ((policy.critic, sb3_model.critic), (policy.critic_target, sb3_model.critic_target)):
        qs = list(theirs_c.q_networks)
        if len(qs) != len(ours_c.q_networks):
            raise ValueError(f"n_critics differ: {len(ours_c.q_networks)} vs SB3 {len(qs)}")
        for oq, tq in zip(ours_c.q_networks, qs):
            pairs += list(zip(oq.layers, _sb3_linears(tq), strict=True))
    for ours_l, theirs_l in pairs:
        if tuple(theirs_l.weight.shape) != tuple(ours_l.weight.shape[1:]):
            raise ValueError(f"layer shapes differ: {tuple(ours_l.weight.shape[1:])} vs SB3 "
                             f"{tuple(theirs_l.weight.shape)} (critic layout or net_arch mismatch)")
    return pairs


def to_sb3(policy: StackedPolicy, k: int, sb3_model: Any) -> Any:
    """Copy seed ``k``'s actor, critic and targets into ``sb3_model`` (in place); returns it."""
    with th.no_grad():
        for ours, theirs in _pairs(policy, sb3_model):
            theirs.weight.copy_(ours.weight[k])
            theirs.bias.copy_(ours.bias[k, 0])
    return sb3_model


__all__ = [
    "ACT_DIM",
    "ACT_HIGH",
    "ACT_LOW",
    "AG",
    "DG",
    "FLAT_ALIGN",
    "OBS_DIM",
    "OBS_KEYS",
    "NetSpec",
    "StackedActor",
    "StackedCritic",
    "StackedLinear",
    "StackedPolicy",
    "StackedQ",
    "flatten_parameters",
    "scale_action",
    "spec_from_config",
    "to_sb3",
    "unscale_action",
]
