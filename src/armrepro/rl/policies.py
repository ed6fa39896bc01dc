"""SB2 architecture-fidelity options for SB3 policies (docs/algorithms.md, ``algo.fidelity``); any off-policy algorithm.

* :class:`ClippedCombinedExtractor` -- SB2 DDPG's ``observation_range=(-5, 5)``: the flattened Dict
  observation is clipped before the MLPs. Actor, critic and both targets each own one
  (``share_features_extractor=False``), so every network input is clipped, as in SB2.
* :func:`tf_init` -- TF1 ``tf.layers.dense`` defaults: glorot-uniform kernels, zero biases; for SB2
  DDPG also the output kernels of the actor and of each Q net ~ U(-3e-3, 3e-3). Targets are re-synced.
* :class:`SB2DDPGCritic` / :class:`SB2DDPGPolicy` -- SB2 DDPG critic layout:
  obs -> fc0 -> ReLU -> concat(action) -> fc1 -> ReLU -> ... -> Linear(1). :func:`critic_layout_policy`
  gives any algorithm's Dict-observation policy with it (DDPG and TD3: :class:`SB2DDPGPolicy`).
  For net_arch [64, 64] and 8 inputs this is Linear(8,64), Linear(70,64), Linear(64,1) = 5 185
  parameters -- the *same count* as SB3's input-concat critic Linear(14,64), Linear(64,64),
  Linear(64,1), so tell the two apart by the layer shapes, not the count.
"""

from __future__ import annotations

import functools
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.td3.policies import MultiInputPolicy
from torch import nn

TF_OUTPUT_INIT = 3e-3  # SB2 DDPG output kernels: tf.random_uniform_initializer(-3e-3, 3e-3)


class ClippedCombinedExtractor(CombinedExtractor):
    """``CombinedExtractor`` (flatten + concatenate the Dict entries) followed by a clip to [-clip, clip]."""

    def __init__(self, observation_space: spaces.Dict, clip: float = 5.0, **kwargs: Any) -> None:
        super().__init__(observation_space, **kwargs)
        if not clip > 0:
            raise ValueError(f"clip must be > 0, got {clip!r}")
        self.clip = float(clip)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:  # type: ignore[override]
        """Concatenated observation, clipped element-wise."""
        return super().forward(observations).clamp(-self.clip, self.clip)


class _ActionAfterFirstLayerQ(nn.Module):
    """One SB2-DDPG Q net: ``head`` on the features, then the action joins before the ``tail``."""

    def __init__(self, features_dim: int, action_dim: int, net_arch: list[int],
                 activation_fn: type[nn.Module]) -> None:
        super().__init__()
        if len(net_arch) < 1:
            raise ValueError("the SB2 DDPG critic layout needs at least one hidden layer")
        self.head = nn.Sequential(nn.Linear(features_dim, net_arch[0]), activation_fn())
        layers: list[nn.Module] = []
        last = net_arch[0] + action_dim
        for width in net_arch[1:]:
            layers += [nn.Linear(last, width), activation_fn()]
            last = width
        layers.append(nn.Linear(last, 1))
        self.tail = nn.Sequential(*layers)

    def forward(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """Q(s, a) with the action entering after the first hidden layer."""
        return self.tail(th.cat([self.head(features), actions], dim=1))


class SB2DDPGCritic(ContinuousCritic):
    """``ContinuousCritic`` whose Q nets take the action after the first hidden layer (SB2 DDPG)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 1,
        share_features_extractor: bool = False,
    ) -> None:
        # Skip ContinuousCritic.__init__ (it would build input-concat Q nets); set up its attributes here.
        BaseModel.__init__(
            self, observation_space, action_space,
            features_extractor=features_extractor, normalize_images=normalize_images,
        )
        action_dim = get_action_dim(self.action_space)
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        self.q_networks: list[nn.Module] = []
        for idx in range(n_critics):
            q_net = _ActionAfterFirstLayerQ(features_dim, action_dim, list(net_arch), activation_fn)
            self.add_module(f"qf{idx}", q_net)
            self.q_networks.append(q_net)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        """All Q estimates; as in SB3, features get critic gradients only if not shared."""
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q_net(features, actions) for q_net in self.q_networks)

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """First Q estimate only (actor loss); no gradient into the features, as in SB3."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](features, actions)


class SB2CriticMixin:
    """A policy whose critics are :class:`SB2DDPGCritic` (the action enters after the first hidden layer)."""

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> SB2DDPGCritic:
        """Build an :class:`SB2DDPGCritic` from the policy's critic kwargs."""
        policy: Any = self  # mixed into an SB3 actor-critic policy (critic_kwargs, device)
        critic_kwargs = policy._update_features_extractor(policy.critic_kwargs, features_extractor)
        return SB2DDPGCritic(**critic_kwargs).to(policy.device)


class SB2DDPGPolicy(SB2CriticMixin, MultiInputPolicy):
    """TD3/DDPG ``MultiInputPolicy`` with the SB2 DDPG critic layout."""


@functools.cache
def critic_layout_policy(algo_class: type) -> type:
    """The Dict-observation policy of SB3 algorithm ``algo_class`` with the SB2 DDPG critic layout.

    DDPG and TD3: :class:`SB2DDPGPolicy`; any other algorithm (SAC, ...): its own ``MultiInputPolicy``
    with :class:`SB2CriticMixin` mixed in.
    """
    base = algo_class.policy_aliases["MultiInputPolicy"]  # type: ignore[attr-defined]
    if issubclass(SB2DDPGPolicy, base):
        return SB2DDPGPolicy
    return type(f"SB2Critic{algo_class.__name__}Policy", (SB2CriticMixin, base),
                {"__module__": __name__, "__doc__": f"{base.__name__} with the SB2 DDPG critic layout."})


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def _output_layers(model: Any) -> list[nn.Linear]:
    """The last Linear of the actor ``mu`` and of each Q net of the online critic."""
    outs = [_linears(model.actor.mu)[-1]]
    outs += [_linears(q)[-1] for q in model.critic.q_networks]
    return outs


def tf_init(model: Any, output_uniform: float | None = None) -> None:
    """TF1-style init of ``model.actor`` / ``model.critic`` in place, then copy them to the targets it has.

    Every ``nn.Linear``: ``xavier_uniform_`` weight (= glorot_uniform), zero bias. If
    ``output_uniform`` is given (SB2 DDPG: 3e-3), the output kernels of the actor and of each Q net
    are drawn from U(-output_uniform, output_uniform) instead (bias still 0). Uses torch's global RNG
    (seeded by SB3 from the model seed), so it is reproducible.
    """
    with th.no_grad():
        for net in (model.actor, model.critic):
            for lin in _linears(net):
                nn.init.xavier_uniform_(lin.weight)
                nn.init.zeros_(lin.bias)
        if output_uniform is not None:
            for lin in _output_layers(model):
                nn.init.uniform_(lin.weight, -output_uniform, output_uniform)
    for online, target in (("actor", "actor_target"), ("critic", "critic_target")):
        if getattr(model, target, None) is not None:  # SAC has no actor target
            getattr(model, target).load_state_dict(getattr(model, online).state_dict())


__all__ = [
    "ClippedCombinedExtractor", "SB2CriticMixin", "SB2DDPGCritic", "SB2DDPGPolicy", "TF_OUTPUT_INIT",
    "critic_layout_policy", "tf_init",
]
