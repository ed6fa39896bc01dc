"""SB3 glue (docs/algorithms.md): exploration, learning rates, update counts, HER, fidelity, save/load, seeds.

Every test uses the real ArmReachEnv and learns for at most a few hundred steps.
"""

from __future__ import annotations

import pickle
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from helpers import glorot_bound
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.her import HerReplayBuffer
from torch import nn

from armrepro.config import Config, compose_config, env_kwargs
from armrepro.rl import (
    SB2DDPG,
    SB2TD3,
    ClippedCombinedExtractor,
    PenaltyHerReplayBuffer,
    SB2DDPGCritic,
    SB2DDPGPolicy,
    SB2HerReplayBuffer,
    build_model,
    load_model,
    make_vec_env,
)
from armrepro.task import ArmReachEnv
from armrepro.task.env import PENALTY_KEY


def make(overrides: list[str], seed: int = 0) -> tuple[Config, Any]:
    cfg = compose_config(["profile=smoke", *overrides])
    return cfg, build_model(cfg, ArmReachEnv(**env_kwargs(cfg)), seed=seed)


def linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


def shapes(module: nn.Module) -> list[tuple[int, int]]:
    return [(lin.in_features, lin.out_features) for lin in linears(module)]


def n_params(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# --- random exploration -------------------------------------------------------------------------
def _random_fraction(model: Any, n: int, learning_starts: int) -> float:
    obs = model.env.reset()
    model._last_obs = obs
    policy_action, _ = model.predict(obs, deterministic=True)
    n_random = 0
    for _ in range(n):
        action, buffer_action = model._sample_action(learning_starts, None, 1)
        np.testing.assert_allclose(buffer_action, model.policy.scale_action(action), atol=1e-6)
        n_random += not np.allclose(action, policy_action)
    return n_random / n


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_random_exploration_fraction_and_none_in_predict(algo: str) -> None:
    cfg, model = make([f"algo={algo}"])
    assert model.random_exploration == 0.3
    model.num_timesteps = 1_000  # after warm-up
    frac = _random_fraction(model, 3_000, cfg.algo.learning_starts)
    assert abs(frac - 0.3) < 0.035, frac  # 4 sigma of a binomial(3000, 0.3) fraction
    if algo == "td3":
        model.num_timesteps = 0  # warm-up: all uniform
        assert _random_fraction(model, 50, cfg.algo.learning_starts) == 1.0
    obs = model.env.reset()
    reference, _ = model.predict(obs, deterministic=True)
    for _ in range(200):  # predict never explores, even non-deterministic
        np.testing.assert_array_equal(model.predict(obs, deterministic=False)[0], reference)
    # collect_rollouts goes through the overridden _sample_action
    calls = []
    original = model._sample_action
    model._sample_action = lambda *a, **k: calls.append(1) or original(*a, **k)
    model.learn(200)
    assert len(calls) == 200 == model.num_timesteps


def test_no_random_exploration_when_zero() -> None:
    cfg, model = make(["algo=ddpg", "algo.random_exploration=0"])
    model.num_timesteps = 1_000
    assert _random_fraction(model, 200, cfg.algo.learning_starts) == 0.0


# --- learning rates and update counts -----------------------------------------------------------
def _lrs(model: Any) -> tuple[float, float]:
    return model.actor.optimizer.param_groups[0]["lr"], model.critic.optimizer.param_groups[0]["lr"]


def test_split_learning_rates() -> None:
    _, ddpg = make(["algo=ddpg"])
    assert isinstance(ddpg, SB2DDPG) and _lrs(ddpg) == (1e-4, 1e-3)  # right after construction
    ddpg.learn(200)
    assert _lrs(ddpg) == (1e-4, 1e-3)
    _, td3 = make(["algo=td3"])
    assert isinstance(td3, SB2TD3) and _lrs(td3) == (3e-4, 3e-4)
    for opt in (ddpg.actor.optimizer, td3.critic.optimizer):
        assert isinstance(opt, th.optim.Adam)
        assert opt.defaults["betas"] == (0.9, 0.999) and opt.defaults["eps"] == 1e-8


@pytest.mark.parametrize("algo, steps, train_at, critic_per, actor_per", [
    ("ddpg", 300, [100, 200, 300], 50, 50),
    ("td3", 400, [200, 300, 400], 100, 50),
])
def test_update_counts_per_train_call(algo: str, steps: int, train_at: list[int], critic_per: int,
                                      actor_per: int) -> None:
    _, model = make([f"algo={algo}"])
    counts = {"actor": 0, "critic": 0}
    for name in counts:
        opt = getattr(model, name).optimizer
        opt.register_step_post_hook(lambda *_, n=name: counts.__setitem__(n, counts[n] + 1))
    log = []
    original = model.train

    def spy(gradient_steps: int, batch_size: int) -> None:
        before = dict(counts)
        original(gradient_steps=gradient_steps, batch_size=batch_size)
        d_critic, d_actor = counts["critic"] - before["critic"], counts["actor"] - before["actor"]
        log.append((model.num_timesteps, d_critic, d_actor))

    model.train = spy
    model.learn(steps)
    assert log == [(t, critic_per, actor_per) for t in train_at]
    assert model.critic.n_critics == (1 if algo == "ddpg" else 2)


# --- HER ----------------------------------------------------------------------------------------
def _spy_sample(buf: Any, batch_size: int) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
    """Sample a batch; return it with the real and virtual buffer indices and the relabelled goals."""
    seen: dict[str, Any] = {}
    real, virt, goals = buf._get_real_samples, buf._get_virtual_samples, buf._sample_goals
    buf._get_real_samples = lambda b, e, env=None: seen.setdefault("real", (b, e)) and real(b, e, env)
    buf._get_virtual_samples = lambda b, e, env=None: seen.setdefault("virt", (b, e)) and virt(b, e, env)

    def goal_spy(b: np.ndarray, e: np.ndarray) -> np.ndarray:
        seen["goals"] = goals(b, e)
        return seen["goals"]

    buf._sample_goals = goal_spy
    try:
        data = buf.sample(batch_size)
    finally:
        del buf._get_real_samples, buf._get_virtual_samples, buf._sample_goals
    return data, seen["real"], seen["virt"], seen["goals"]


@pytest.mark.parametrize("relabel_penalty", [True, False])
def test_her_relabelled_rewards(relabel_penalty: bool) -> None:
    _, model = make(["algo=td3", f"her.relabel_penalty={str(relabel_penalty).lower()}"])
    model.learn(300)
    buf, env = model.replay_buffer, model.env.envs[0].unwrapped
    assert isinstance(buf, SB2HerReplayBuffer) and buf.relabel_penalty is relabel_penalty
    assert buf.copy_info_dict is True and buf.buffer_size == 10_000
    data, (rb, re_), (vb, ve), goals = _spy_sample(buf, 128)
    n_virtual = int(0.8 * 128)
    assert len(vb) == n_virtual and len(rb) == 128 - n_virtual
    rewards = data.rewards.numpy().ravel()
    next_ag = buf.next_observations["achieved_goal"][vb, ve]
    np.testing.assert_array_equal(data.observations["desired_goal"].numpy()[-n_virtual:], goals)
    np.testing.assert_array_equal(data.next_observations["desired_goal"].numpy()[-n_virtual:], goals)

    stored_penalty = np.array([info[PENALTY_KEY] for info in buf.infos[vb, ve]])
    free = env.compute_reward(next_ag, goals, [{PENALTY_KEY: 0.0}] * n_virtual)
    if relabel_penalty:
        assert np.all(stored_penalty < 0)  # the stored infos carry the step's activation penalty
        expected = env.compute_reward(next_ag, goals, list(buf.infos[vb, ve]))
        np.testing.assert_allclose(expected, free + stored_penalty)
        np.testing.assert_allclose(rewards[-n_virtual:], expected, atol=1e-6)
    else:
        assert np.all(stored_penalty == 0.0)
        np.testing.assert_allclose(rewards[-n_virtual:], free, atol=1e-6)
    # real rows: the env's step reward as stored, penalty always included
    real_rewards = rewards[:-n_virtual]
    np.testing.assert_array_equal(real_rewards, buf.rewards[rb, re_])
    real_free = env.compute_reward(buf.next_observations["achieved_goal"][rb, re_],
                                   buf.next_observations["desired_goal"][rb, re_],
                                   [{PENALTY_KEY: 0.0}] * len(rb))
    assert np.all(real_rewards < real_free - 1e-6)


def test_sb2_compat_virtual_dones_are_zero() -> None:
    _, model = make(["algo=td3", "her.sb2_compat=true"])
    _, stock = make(["algo=td3", "her.sb2_compat=false"])
    for m in (model, stock):
        m.learn(250)
    assert type(stock.replay_buffer) is PenaltyHerReplayBuffer
    assert isinstance(stock.replay_buffer, HerReplayBuffer)
    n_virtual = int(0.8 * 128)
    sb2 = np.concatenate([model.replay_buffer.sample(128).dones.numpy().ravel() for _ in range(20)])
    sb3 = [stock.replay_buffer.sample(128).dones.numpy().ravel() for _ in range(20)]
    assert sb2.reshape(20, 128)[:, -n_virtual:].max() == 0.0
    assert sb2.reshape(20, 128)[:, :-n_virtual].max() == 1.0  # real reach ends stay terminal
    assert max(d[-n_virtual:].max() for d in sb3) == 1.0  # stock SB3 copies the real done


def _coded_buffer(cls: type, length: int = 6, n_episodes: int = 3) -> Any:
    """A HER buffer whose next achieved goal encodes (episode, state index t+1) of each step."""
    env = ArmReachEnv()
    vec = DummyVecEnv([lambda: env])
    buf = cls(100, env.observation_space, env.action_space, env=vec, copy_info_dict=True)
    for ep in range(n_episodes):
        for t in range(length):
            obs = {"observation": np.zeros((1, 4), np.float32),
                   "achieved_goal": np.array([[ep, t]], np.float32),
                   "desired_goal": np.zeros((1, 2), np.float32)}
            nxt = dict(obs, achieved_goal=np.array([[ep, t + 1]], np.float32))
            buf.add(obs, nxt, np.zeros((1, 6), np.float32), np.zeros(1), np.array([t == length - 1]),
                    [{PENALTY_KEY: -0.1}])
    return buf


@pytest.mark.parametrize("cls, uses_final", [(SB2HerReplayBuffer, False), (PenaltyHerReplayBuffer, True)])
def test_future_goals_and_final_state(cls: type, uses_final: bool) -> None:
    length, n_episodes = 6, 3
    buf = _coded_buffer(cls, length, n_episodes)
    idx = np.repeat(np.arange(length * n_episodes), 400)
    goals = buf._sample_goals(idx, np.zeros_like(idx))
    ep, state = goals[:, 0].astype(int), goals[:, 1].astype(int)
    t, ep_of = idx % length, idx // length
    assert np.all(ep == ep_of)  # goals come from the same episode
    assert np.all(state >= t + 1)  # ... and from the future
    not_last = t < length - 1
    if uses_final:  # SB3: s_{t+1} .. s_T (inclusive)
        assert np.any(state[not_last] == length)
    else:  # SB2: s_{t+1} .. s_{T-1}, never s_T (falls back to s_T only for t = T-1)
        assert np.all(state[not_last] <= length - 1)
        assert np.all(state[~not_last] == length)
        for tt in range(length - 1):  # every allowed future state is drawn
            assert set(state[t == tt]) == set(range(tt + 1, length))


def test_her_reach_must_end_before_first_training() -> None:
    with pytest.raises(ValueError, match="config key 'env.timeout'"):  # validation rejects it first
        compose_config(["algo=ddpg", "env.timeout=3.0"])  # 150-step reaches, DDPG trains from step 100
    cfg = compose_config(["algo=ddpg"])
    cfg = replace(cfg, env=replace(cfg.env, timeout=3.0))  # past validation: build_model checks it too
    with pytest.raises(ValueError, match="config key 'env.timeout'"):
        build_model(cfg, ArmReachEnv(**env_kwargs(cfg)), seed=0)
    cfg = compose_config(["algo=ddpg", "env.timeout=3.0", "her=false"])
    assert isinstance(build_model(cfg, ArmReachEnv(**env_kwargs(cfg)), seed=0), SB2DDPG)
    cfg = compose_config(["algo=ddpg", "env.timeout=3.0", "algo.learning_starts=150"])  # first train at 200
    venv = DummyVecEnv([lambda: ArmReachEnv(**env_kwargs(cfg))])
    assert isinstance(build_model(cfg, venv, seed=0), SB2DDPG)


# --- fidelity options ---------------------------------------------------------------------------
def test_obs_clip_binds_at_5_for_ddpg_only() -> None:
    _, ddpg = make(["algo=ddpg"])
    _, td3 = make(["algo=td3"])
    obs = {"observation": np.array([[1.0, 1.0, 28.0, -28.0]], np.float32),
           "achieved_goal": np.array([[1.0, 1.0]], np.float32),
           "desired_goal": np.array([[0.5, 0.5]], np.float32)}
    t_obs = obs_as_tensor(obs, "cpu")
    for net in (ddpg.actor, ddpg.critic, ddpg.actor_target, ddpg.critic_target):
        assert isinstance(net.features_extractor, ClippedCombinedExtractor)
        f = net.extract_features(t_obs, net.features_extractor)
        assert f.shape == (1, 8) and f.max().item() == 5.0 and f.min().item() == -5.0
    f = td3.actor.extract_features(t_obs, td3.actor.features_extractor)
    assert f.max().item() == 28.0 and f.min().item() == -28.0
    # the clip changes the actor's output for fast joints
    _, no_clip = make(["algo=ddpg", "algo.fidelity.obs_clip=null"])
    no_clip.policy.load_state_dict(ddpg.policy.state_dict())
    assert not th.allclose(ddpg.actor(t_obs), no_clip.actor(t_obs))


def test_tf_init_ranges() -> None:
    _, ddpg = make(["algo=ddpg"])
    outputs = [linears(ddpg.actor.mu)[-1]] + [linears(q)[-1] for q in ddpg.critic.q_networks]
    for net in (ddpg.actor, ddpg.critic, ddpg.actor_target, ddpg.critic_target):
        for lin in linears(net):
            assert th.count_nonzero(lin.bias) == 0
    for lin in outputs:
        assert lin.weight.abs().max() <= 3e-3
    for lin in linears(ddpg.actor.mu)[:-1] + [linears(q)[0] for q in ddpg.critic.q_networks]:
        bound = glorot_bound(lin)
        assert lin.weight.abs().max() <= bound and lin.weight.abs().max() > 0.9 * bound
    for online, target in ((ddpg.actor, ddpg.actor_target), (ddpg.critic, ddpg.critic_target)):
        for a, b in zip(online.parameters(), target.parameters(), strict=True):
            assert th.equal(a, b)
    _, td3 = make(["algo=td3"])  # glorot everywhere, no small output layer
    out = linears(td3.actor.mu)[-1]
    assert out.weight.abs().max() > 3e-3 and out.weight.abs().max() <= glorot_bound(out)
    assert all(th.count_nonzero(lin.bias) == 0 for lin in linears(td3.critic))
    _, torch_init = make(["algo=td3", "algo.fidelity.tf_init=false"])
    assert all(th.count_nonzero(lin.bias) > 0 for lin in linears(torch_init.critic))


def test_sb2_ddpg_critic_layout() -> None:
    _, sb2 = make(["algo=ddpg"])
    _, stock = make(["algo=ddpg", "algo.fidelity.critic_action_after_first_layer=false"])
    assert isinstance(sb2.policy, SB2DDPGPolicy) and isinstance(sb2.critic, SB2DDPGCritic)
    assert isinstance(sb2.critic_target, SB2DDPGCritic) and not isinstance(stock.critic, SB2DDPGCritic)
    q, q_stock = sb2.critic.q_networks[0], stock.critic.q_networks[0]
    assert shapes(q) == [(8, 64), (70, 64), (64, 1)]
    assert shapes(q_stock) == [(14, 64), (64, 64), (64, 1)]
    assert n_params(q) == n_params(q_stock) == 5185  # same count: the count alone cannot tell them apart
    obs = sb2.env.reset()
    t_obs = obs_as_tensor(obs, "cpu")
    act = th.rand(1, 6) * 2 - 1
    feats = sb2.critic.extract_features(t_obs, sb2.critic.features_extractor)
    l0, l1, l2 = linears(q)
    manual = l2(th.relu(l1(th.cat([th.relu(l0(feats)), act], 1))))
    assert th.allclose(sb2.critic(t_obs, act)[0], manual)
    assert th.allclose(sb2.critic.q1_forward(t_obs, act), manual)


# --- save / load, seeding -----------------------------------------------------------------------
def test_save_load_keeps_settings(tmp_path: Path) -> None:
    cfg, model = make(["algo=ddpg"])
    model.learn(200)
    model.save(tmp_path / "model.zip")
    loaded = load_model(tmp_path / "model.zip", make_vec_env(cfg), cfg)
    assert type(loaded) is SB2DDPG
    with pytest.raises(TypeError, match="needs the run's Config"):  # a bare name: SB3's own (pickling) load
        load_model(tmp_path / "model.zip", make_vec_env(cfg), "ddpg")  # type: ignore[arg-type]
    assert (loaded.random_exploration, loaded.actor_lr, loaded.critic_lr) == (0.3, 1e-4, 1e-3)
    assert _lrs(loaded) == (1e-4, 1e-3)
    assert isinstance(loaded.critic, SB2DDPGCritic)
    assert isinstance(loaded.actor.features_extractor, ClippedCombinedExtractor)
    assert isinstance(loaded.replay_buffer, SB2HerReplayBuffer) and loaded.replay_buffer.buffer_size == 10_000
    for a, b in zip(model.policy.parameters(), loaded.policy.parameters(), strict=True):
        assert th.equal(a, b)
    obs = loaded.env.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  loaded.predict(obs, deterministic=True)[0])
    loaded.learn(100, reset_num_timesteps=False)  # trains again on the reloaded settings
    assert _lrs(loaded) == (1e-4, 1e-3) and loaded.num_timesteps == 300


def test_make_vec_env_is_monitored_and_picklable() -> None:
    cfg = compose_config(["profile=smoke", "strength=0.5"])
    venv = pickle.loads(pickle.dumps(make_vec_env(cfg)))
    assert isinstance(venv, DummyVecEnv) and isinstance(venv.envs[0], Monitor)
    assert venv.envs[0].unwrapped.params.strength == 0.5


def test_same_seed_bit_identical_parameters() -> None:
    cfg = compose_config(["profile=smoke", "algo=td3"])
    runs = []
    for seed in (3, 3, 4):
        model = build_model(cfg, make_vec_env(cfg), seed=seed)
        model.learn(300)
        runs.append([p.detach().clone() for p in model.policy.parameters()])
    assert all(th.equal(a, b) for a, b in zip(runs[0], runs[1], strict=True))
    assert not all(th.equal(a, b) for a, b in zip(runs[0], runs[2], strict=True))
