"""One batched TD3 / DDPG gradient step for K seeds, equal per seed to SB3's ``TD3.train`` step.

Per seed k, exactly what ``stable_baselines3.td3.TD3.train`` does for one gradient step (SB3's
``DDPG`` is TD3 with ``policy_delay=1``, no target smoothing and one critic):

1. target: a' = clamp(pi'(s') + clamp(noise, -c, c), -1, 1); y = r + (1 - d) gamma min_i Q'_i(s', a');
2. critic step: sum_i mean_B (Q_i(s, a) - y)^2, Adam;
3. every ``policy_delay``-th update (SB3's global counter ``_n_updates``, starting at 1): actor step on
   -mean_B Q_1(s, pi(s)) with the *updated* critic, then polyak ``target <- (1 - tau) target + tau
   online`` for the critic, then the actor.

The K seeds' losses are summed before one backward pass: the gradient of seed k's parameters is
the gradient of seed k's loss alone. ``torch.optim.Adam`` on the stacked parameters is element-wise,
hence K independent Adams (all K share the step count, as they are always updated together).
``torch.autograd.grad`` computes only the gradients each step needs (the actor step never forms
critic parameter gradients).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch as th

from armrepro.algorithms import batched_names
from armrepro.batched.nets import StackedPolicy
from armrepro.config import AlgoName, Config
from armrepro.rl.build import ADAM_KWARGS


@dataclass(frozen=True)
class UpdateConf:
    """Hyperparameters of one gradient step."""

    gamma: float = 0.99
    tau: float = 0.005
    policy_delay: int = 2
    target_policy_noise: float = 0.2  # 0 = no target smoothing (DDPG)
    target_noise_clip: float = 0.5
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    #: SB2 DDPG order: the actor gradient is computed with the critic *before* this step's critic
    #: update (SB2 evaluates both gradients in one session run). False = SB3 (after), the default.
    actor_grad_before_critic_step: bool = False


#: The algorithms this update implements: the registry's rows marked ``batched`` (``armrepro.algorithms``).
SUPPORTED: tuple[str, ...] = tuple(batched_names())


def require_supported(name: str) -> None:
    """ValueError unless the batched backend implements algorithm ``name``."""
    if str(name) not in SUPPORTED:
        raise ValueError(f"the batched backend implements {list(SUPPORTED)}, not algorithm {str(name)!r}; "
                         "use backend=sb3")


def update_conf_from_config(cfg: Config) -> UpdateConf:
    """The SB3 model's effective settings for ``cfg`` (``SB2DDPG``: no smoothing, split lrs)."""
    a = cfg.algo
    require_supported(a.name)
    ddpg = a.name == AlgoName.ddpg
    return UpdateConf(
        gamma=float(a.gamma),
        tau=float(a.tau),
        policy_delay=1 if ddpg else int(a.policy_delay),
        target_policy_noise=0.0 if ddpg else float(a.target_policy_noise),
        target_noise_clip=0.0 if ddpg else float(a.target_noise_clip),
        actor_lr=float(a.actor_lr if a.actor_lr is not None else a.learning_rate),
        critic_lr=float(a.critic_lr if a.critic_lr is not None else a.learning_rate),
    )


@th.no_grad()
def polyak(params: Sequence[th.Tensor], targets: Sequence[th.Tensor], tau: float) -> None:
    """SB3 ``polyak_update``: target <- target (1 - tau), then target += tau param (in place)."""
    for p, t in zip(params, targets, strict=True):
        t.mul_(1 - tau)
        th.add(t, p, alpha=tau, out=t)


def draw_target_noise(gens: Sequence[th.Generator], n: int, batch: int, std: float,
                      act_dim: int = 6) -> th.Tensor:
    """Target-smoothing noise N(0, std) for ``n`` updates: (n, K, B, A), seed k from ``gens[k]`` only."""
    out = th.empty(len(gens), n, batch, act_dim)
    for k, g in enumerate(gens):
        out[k].normal_(0.0, std, generator=g)
    return out.transpose(0, 1)


def _flat_grad(grads: Sequence[th.Tensor], flat: th.Tensor) -> th.Tensor:
    """The parameters' gradients in ``flat``'s layout (:func:`~armrepro.batched.nets.flatten_parameters`: zero padding last)."""
    n_pad = flat.numel() - sum(g.numel() for g in grads)
    return th.cat([*(g.reshape(-1) for g in grads), flat.new_zeros(n_pad)])


class BatchedLearner:
    """Stacked Adam optimisers and the update rule for a :class:`StackedPolicy`.

    Each optimiser holds one parameter: the network's flat buffer (``StackedPolicy.flat``), which
    the layer parameters are views of; gradients are concatenated in the same order. Adam being
    element-wise, this equals one Adam per layer, per seed.
    """

    def __init__(self, policy: StackedPolicy, conf: UpdateConf) -> None:
        self.policy, self.conf = policy, conf
        self.actor_params = list(policy.actor.parameters())
        self.critic_params = list(policy.critic.parameters())
        self.actor_flat = th.nn.Parameter(policy.flat["actor"])
        self.critic_flat = th.nn.Parameter(policy.flat["critic"])
        # fused: one kernel per step instead of ~10 element-wise passes over the buffer (same formula)
        self.actor_opt = th.optim.Adam([self.actor_flat], lr=conf.actor_lr, fused=True, **ADAM_KWARGS)
        self.critic_opt = th.optim.Adam([self.critic_flat], lr=conf.critic_lr, fused=True, **ADAM_KWARGS)
        self.n_updates = 0

    def adam_moments(self, net: str) -> list[tuple[th.Tensor, th.Tensor]]:
        """(exp_avg, exp_avg_sq) of every parameter of ``net`` ("actor" / "critic"), shaped like it."""
        opt, flat, params = ((self.actor_opt, self.actor_flat, self.actor_params) if net == "actor"
                             else (self.critic_opt, self.critic_flat, self.critic_params))
        st = opt.state[flat]
        out, offset = [], 0
        for p in params:
            n = p.numel()
            out.append((st["exp_avg"][offset:offset + n].view_as(p), st["exp_avg_sq"][offset:offset + n].view_as(p)))
            offset += n
        return out

    def update(self, obs: th.Tensor, act: th.Tensor, next_obs: th.Tensor, reward: th.Tensor,
               done: th.Tensor, noise: th.Tensor | None = None) -> tuple[th.Tensor, th.Tensor | None]:
        """One gradient step for all K seeds; inputs (K, B, .), reward/done (K, B, 1).

        ``noise`` (K, B, A): target-smoothing noise N(0, target_policy_noise) before clipping; None
        means no smoothing (DDPG). Returns the per-seed critic loss and actor loss (None if delayed).
        """
        c, pol = self.conf, self.policy
        self.n_updates += 1
        with th.no_grad():
            next_a = pol.actor_target(next_obs)
            if noise is not None and c.target_policy_noise > 0:
                next_a = next_a + noise.clamp(-c.target_noise_clip, c.target_noise_clip)
            next_a = next_a.clamp(-1, 1)
            next_qs = pol.critic_target(next_obs, next_a)
            next_q = next_qs[0]
            for q in next_qs[1:]:
                next_q = th.minimum(next_q, q)
            target = reward + (1 - done) * c.gamma * next_q

        actor_step = self.n_updates % c.policy_delay == 0
        actor_grads = None
        if actor_step and c.actor_grad_before_critic_step:
            actor_grads, per_seed_a = self._actor_grads(obs)

        current = pol.critic(obs, act)
        per_seed = sum(((q - target) ** 2).mean(dim=(1, 2)) for q in current)
        assert isinstance(per_seed, th.Tensor)
        grads = th.autograd.grad(per_seed.sum(), self.critic_params)
        self.critic_flat.grad = _flat_grad(grads, self.critic_flat)
        self.critic_opt.step()
        critic_loss = per_seed.detach()

        actor_loss = None
        if actor_step:
            if actor_grads is None:
                actor_grads, per_seed_a = self._actor_grads(obs)
            self.actor_flat.grad = actor_grads
            self.actor_opt.step()
            polyak([pol.flat["critic"]], [pol.flat["critic_target"]], c.tau)
            polyak([pol.flat["actor"]], [pol.flat["actor_target"]], c.tau)
            actor_loss = per_seed_a.detach()
        return critic_loss, actor_loss

    def _actor_grads(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Flat actor gradient of sum_k -mean_B Q_1(s, pi(s)), and the per-seed actor loss."""
        pol = self.policy
        per_seed_a = -pol.critic.q1(obs, pol.actor(obs)).mean(dim=(1, 2))
        grads = th.autograd.grad(per_seed_a.sum(), self.actor_params)
        return _flat_grad(grads, self.actor_flat), per_seed_a

    def seed_adam_state(self, k: int) -> dict[str, Any]:
        """Seed ``k``'s Adam state: step counts and per-parameter moment slices (for checkpoints)."""
        out: dict[str, Any] = {}
        for net, opt, flat in (("actor", self.actor_opt, self.actor_flat), ("critic", self.critic_opt, self.critic_flat)):
            if flat not in opt.state:
                out[net] = None
                continue
            out[net] = {"step": opt.state[flat]["step"].clone(),
                        "moments": [(m[k].clone(), v[k].clone()) for m, v in self.adam_moments(net)]}
        return out

    def load_seed_adam_states(self, states: Sequence[dict[str, Any]]) -> None:
        """Restore :meth:`seed_adam_state` of every seed (in seed order)."""
        for net, opt, flat in (("actor", self.actor_opt, self.actor_flat), ("critic", self.critic_opt, self.critic_flat)):
            if states[0][net] is None:
                opt.state.clear()
                continue
            opt.state[flat] = {"step": states[0][net]["step"].clone(), "exp_avg": th.zeros_like(flat),
                               "exp_avg_sq": th.zeros_like(flat)}
            for i, (m, v) in enumerate(self.adam_moments(net)):
                m.copy_(th.stack([s[net]["moments"][i][0] for s in states]))
                v.copy_(th.stack([s[net]["moments"][i][1] for s in states]))


__all__ = ["BatchedLearner", "UpdateConf", "draw_target_noise", "polyak", "update_conf_from_config"]
