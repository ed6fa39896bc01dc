"""Batched backend (armrepro.batched): per-seed equality with SB3 / ArmReachEnv / run_reaches, HER, seeds."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from helpers import curve_without_timing, flatten_obs, from_sb3, replay_final_eval, smoke, unflatten_obs
from stable_baselines3.common.type_aliases import DictReplayBufferSamples

from armrepro.batched.buffer import BatchedReplayBuffer, HerSpec, RewardFn
from armrepro.batched.envs import BatchedArmEnv
from armrepro.batched.evaluation import run_reaches_batched
from armrepro.batched.nets import StackedPolicy, scale_action, spec_from_config, to_sb3, unscale_action
from armrepro.batched.trainer import BatchedTrainer
from armrepro.batched.update import BatchedLearner, update_conf_from_config
from armrepro.config import Config, env_kwargs
from armrepro.logs import read_reach_log
from armrepro.rl.build import build_model
from armrepro.runs import layout, load_controller
from armrepro.runs.evaluation import run_reaches
from armrepro.runs.driver import train_runs as train_condition
from armrepro.runs.identity import config_hash, run_key
from armrepro.runs.schedule import eval_seed
from armrepro.task import ArmReachEnv, EnvConf
from armrepro.task.env import PENALTY_KEY

ATOL = 1e-6  # float32 rounding after a few Adam steps


def sb3_models(cfg: Config, seeds: list[int]) -> list[Any]:
    models = [build_model(cfg, ArmReachEnv(**env_kwargs(cfg)), seed=s) for s in seeds]
    for m in models:
        m.set_logger(configure(None, [""]))
    return models


def stacked_from(cfg: Config, models: list[Any]) -> StackedPolicy:
    pol = StackedPolicy(len(models), spec_from_config(cfg))
    for k, m in enumerate(models):
        from_sb3(pol, k, m)
    return pol


# --- nets ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_weight_copy_roundtrip_and_forward(algo: str) -> None:
    cfg = smoke(f"algo={algo}")
    models = sb3_models(cfg, [0, 1])
    pol = stacked_from(cfg, models)
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 6, (2, 5, 8)).astype(np.float32)  # beyond the DDPG clip
    act = rng.uniform(-1, 1, (2, 5, 6)).astype(np.float32)
    with th.no_grad():
        a = pol.actor(th.as_tensor(obs))
        qs = pol.critic(th.as_tensor(obs), th.as_tensor(act))
        for k, m in enumerate(models):
            o = {n: th.as_tensor(v) for n, v in unflatten_obs(obs[k]).items()}
            np.testing.assert_allclose(a[k].numpy(), m.actor(o).numpy(), atol=1e-6)
            for q, q_sb3 in zip(qs, m.critic(o, th.as_tensor(act[k]))):
                np.testing.assert_allclose(q[k].numpy(), q_sb3.numpy(), atol=1e-5)
    # predict of an SB3 model that received seed 1's weights = the stacked actor + rescale
    fresh = sb3_models(cfg, [7])[0]
    to_sb3(pol, 1, fresh)
    env_a = fresh.predict(unflatten_obs(obs[1, 0]), deterministic=True)[0]
    np.testing.assert_allclose(env_a, unscale_action(pol.predict(obs[:, :1])[1, 0]), atol=1e-6)
    np.testing.assert_array_equal(env_a, unscale_action(pol.predict(obs[:, :1], exact=True)[1, 0]))
    assert (unscale_action(np.array([[-1.0] * 6, [1.0] * 6], np.float32)) == [[0] * 6, [1] * 6]).all()
    np.testing.assert_allclose(scale_action(unscale_action(a.numpy())), a.numpy(), atol=1e-6)
    back = StackedPolicy(1, spec_from_config(cfg))
    from_sb3(back, 0, fresh)
    for n, v in back.state_dict().items():
        assert th.equal(v[0], pol.state_dict()[n][1]), n


def test_tf_init_per_seed_generators() -> None:
    cfg = smoke("algo=ddpg")
    gens = lambda seeds: [th.Generator().manual_seed(s) for s in seeds]
    p2, p3 = StackedPolicy(2, spec_from_config(cfg)), StackedPolicy(3, spec_from_config(cfg))
    p2.init_weights(gens([5, 6]))
    p3.init_weights(gens([9, 5, 6]))
    for n, v in p2.state_dict().items():
        assert th.equal(v, p3.state_dict()[n][1:]), n  # a seed's init does not depend on the others
    lin0 = p2.actor.layers[0]
    bound = np.sqrt(6 / (8 + 64))
    assert lin0.weight.abs().max() <= bound and lin0.weight.abs().max() > 0.9 * bound
    assert p2.actor.layers[-1].weight.abs().max() <= 3e-3  # DDPG output kernels
    assert p2.critic.q_networks[0].layers[-1].weight.abs().max() <= 3e-3
    assert all(float(lin.bias.detach().abs().max()) == 0 for lin in p2.actor.layers)
    assert th.equal(p2.actor_target.layers[1].weight, p2.actor.layers[1].weight)
    assert [tuple(lin.weight.shape[1:]) for lin in p2.critic.q_networks[0].layers] == [(64, 8), (64, 70), (1, 64)]


# --- update -------------------------------------------------------------------------------------
def _fake_batches(rng: np.random.Generator, n: int, K: int, B: int) -> list[tuple[np.ndarray, ...]]:
    out = []
    for _ in range(n):
        out.append((rng.normal(0, 4, (K, B, 8)).astype(np.float32), rng.uniform(-1, 1, (K, B, 6)).astype(np.float32),
                    rng.normal(0, 4, (K, B, 8)).astype(np.float32), rng.normal(0, 1, (K, B, 1)).astype(np.float32),
                    (rng.random((K, B, 1)) < 0.2).astype(np.float32)))
    return out


def _adam_state(opt: th.optim.Optimizer, params: list[th.Tensor]) -> list[th.Tensor]:
    return [opt.state[p][n] for p in params for n in ("exp_avg", "exp_avg_sq")]


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_batched_update_equals_sb3_per_seed(algo: str) -> None:
    cfg = smoke(f"algo={algo}")
    K, B, n_updates = 3, int(cfg.algo.batch_size), 3
    models = sb3_models(cfg, list(range(K)))
    pol = stacked_from(cfg, models)
    learner = BatchedLearner(pol, update_conf_from_config(cfg))
    batches = _fake_batches(np.random.default_rng(1), n_updates, K, B)
    std = learner.conf.target_policy_noise
    assert (std > 0) == (algo == "td3") and learner.conf.policy_delay == (2 if algo == "td3" else 1)
    snapshots: dict[int, list[StackedPolicy]] = {}
    for k, m in enumerate(models):
        feed = iter(batches)

        def sample(batch_size: int, env: Any = None, k: int = k, feed: Any = feed) -> DictReplayBufferSamples:
            o, a, no, r, d = next(feed)
            return DictReplayBufferSamples(
                observations={n: th.as_tensor(v) for n, v in unflatten_obs(o[k]).items()},
                actions=th.as_tensor(a[k]),
                next_observations={n: th.as_tensor(v) for n, v in unflatten_obs(no[k]).items()},
                dones=th.as_tensor(d[k]), rewards=th.as_tensor(r[k]))

        m.replay_buffer.sample = sample
        th.manual_seed(100 + k)  # SB3 draws the target noise from torch's global generator
        for i in range(n_updates):
            m.train(1, B)
            snapshots.setdefault(i, []).append(stacked_from(cfg, [m]))
    gens = [th.Generator().manual_seed(100 + k) for k in range(K)]
    for i, b in enumerate(batches):
        noise = th.stack([th.empty(B, 6).normal_(0.0, std, generator=g) for g in gens]) if std > 0 else None
        _, actor_loss = learner.update(*(th.as_tensor(x) for x in b), noise=noise)
        assert (actor_loss is None) == (algo == "td3" and i % 2 == 0)  # SB3: actor when _n_updates % 2 == 0
        for k in range(K):
            ref = snapshots[i][k].state_dict()
            for n, v in pol.state_dict().items():
                np.testing.assert_allclose(v[k].numpy(), ref[n][0].numpy(), atol=ATOL, rtol=0, err_msg=f"{n} #{i}")
    assert learner.n_updates == models[0]._n_updates == n_updates
    for k, m in enumerate(models):  # the stacked Adam moments are the K Adams' moments
        for net, opt, sb3_opt, sb3_params in (
                ("critic", learner.critic_opt, m.critic.optimizer, list(m.critic.parameters())),
                ("actor", learner.actor_opt, m.actor.optimizer, list(m.actor.parameters()))):
            ours = [t for pair in learner.adam_moments(net) for t in pair]
            theirs = _adam_state(sb3_opt, [p for p in sb3_params if p in sb3_opt.state])
            assert len(ours) == len(theirs)
            for a, b in zip(ours, theirs):
                # stacked weights (K, out, in) = nn.Linear layout; biases (K, 1, out)
                np.testing.assert_allclose(a[k].reshape(b.shape).numpy(), b.numpy(), atol=1e-7, rtol=1e-4)
            assert [g["lr"] for g in opt.param_groups] == [g["lr"] for g in sb3_opt.param_groups]
    if algo == "ddpg":
        assert learner.actor_opt.param_groups[0]["lr"] == 1e-4 and learner.critic_opt.param_groups[0]["lr"] == 1e-3


# --- environment --------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["additive", "entry"])
def test_batched_env_equals_arm_reach_envs(mode: str) -> None:
    kw = {"config": EnvConf(terminate_on_success=False, reward_mode=mode)}
    seeds = [3, 11, 12]
    benv = BatchedArmEnv(len(seeds), kw)
    envs = [ArmReachEnv(**kw) for _ in seeds]
    flat = benv.reset(seeds)
    for k, (e, s) in enumerate(zip(envs, seeds)):
        o, info = e.reset(seed=s)
        np.testing.assert_array_equal(flat[k], flatten_obs(o))
        assert benv.flags[k][0] == info["in_target"]
    rng = np.random.default_rng(0)
    n_end = 0
    for step in range(130):
        u = rng.uniform(-0.2, 1.2, (len(seeds), 6))
        if step >= 60:
            u[:, :] = [0.1, 0.05, 0.3, 0.1, 0.35, 0.1]  # a steady posture: some reaches succeed
        out = benv.step(u)
        for k, e in enumerate(envs):
            o, r, term, trunc, info = e.step(u[k])
            np.testing.assert_array_equal(out.obs[k], flatten_obs(o))
            assert out.reward[k] == r and out.penalty[k] == info[PENALTY_KEY]
            assert out.in_target[k] == info["in_target"] and (out.terminated[k], out.truncated[k]) == (term, trunc)
            if term or trunc:
                n_end += 1
                assert out.success[k] == info["is_success"]
                assert np.isnan(out.time_to_target[k]) == np.isnan(info["time_to_target"])
                e.reset()
        ended = out.terminated | out.truncated
        if ended.any():
            flat = benv.reset_seeds(ended)
            for k in np.flatnonzero(ended):
                np.testing.assert_array_equal(flat[k], flatten_obs(envs[k]._obs()))
    assert n_end == 2 * len(seeds)


def test_batched_evaluation_equals_run_reaches() -> None:
    cfg = smoke("algo=td3")
    models = sb3_models(cfg, [0, 1, 2])
    pol = stacked_from(cfg, models)
    with th.no_grad():  # a policy that holds a posture, so that some reaches succeed
        pol.actor.layers[-1].bias[:] = th.tensor([-0.6, -0.8, -0.2, -0.6, 0.0, -0.6])

    def policy(flat: np.ndarray) -> np.ndarray:
        return unscale_action(pol.predict(flat[:, None, :], exact=True)[:, 0])

    seeds = [eval_seed(s) for s in (0, 1, 2)]
    tables = run_reaches_batched(policy, env_kwargs(cfg), 6, seeds)
    for k, s in enumerate(seeds):
        to_sb3(pol, k, models[k])
        ref = run_reaches(lambda o, m=models[k]: m.predict(o, deterministic=True)[0], ArmReachEnv(**env_kwargs(cfg)), 6, s)
        pd.testing.assert_frame_equal(tables[k], ref, check_exact=True)


# --- HER buffer ---------------------------------------------------------------------------------
def _filled_her_buffer(her: HerSpec, capacity: int = 260, steps: int = 400) -> tuple[BatchedReplayBuffer, ArmReachEnv,
                                                                                     list[np.ndarray]]:
    K = 2
    env = BatchedArmEnv(K, {})
    buf = BatchedReplayBuffer(K, capacity, her, RewardFn(env.task))
    obs = env.reset([0, 1])
    rng = np.random.default_rng(0)
    pens = []
    for _ in range(steps):
        u = rng.uniform(0, 1, (K, 6)).astype(np.float32)
        out = env.step(u)
        buf.add(obs, out.obs, scale_action(u), out.reward.astype(np.float32), out.terminated, out.truncated,
                out.penalty)
        pens.append(out.penalty)
        ended = out.terminated | out.truncated
        obs = env.reset_seeds(ended) if ended.any() else out.obs
    return buf, env.task, pens


@pytest.mark.parametrize("sb2_compat, relabel_penalty", [(True, True), (False, True), (True, False)])
def test_her_relabelling(sb2_compat: bool, relabel_penalty: bool) -> None:
    her = HerSpec(4, "future", sb2_compat, relabel_penalty)
    buf, task, pens = _filled_her_buffer(her)
    B = 128
    nv = int(her.her_ratio * B)
    assert nv == 102
    idx, goal_idx = buf.sample_indices([np.random.default_rng(k) for k in range(2)], 3, B)
    b = buf.gather(idx, goal_idx)
    assert b.obs.shape == (3, 2, B, 8) and b.rew.shape == (3, 2, B, 1)
    for k in range(2):
        rows, goals = idx[:, k].ravel(), goal_idx[:, k]
        assert np.all(buf.ep_length[k, rows] > 0)  # only finished episodes (none overwritten in part)
        v = idx[:, k, B - nv:]
        # the goal comes from the same episode, later than t (SB2: never the last next state)
        start, length = buf.ep_start[k, v], buf.ep_length[k, v]
        t = (v - start) % buf.capacity
        j = (goals - start) % buf.capacity
        assert np.all(j >= t) and np.all(j < length)
        if sb2_compat:
            assert np.all((j <= length - 2) | (t == length - 1))
        else:
            assert np.any(j == length - 1)
        g = b.obs[:, k, B - nv:, 2:4]
        np.testing.assert_array_equal(g, buf.next_obs[k, goals, 0:2])
        np.testing.assert_array_equal(b.next_obs[:, k, B - nv:, 2:4], g)
        # the env's reward with the penalty of the action actually taken (0 without relabel_penalty)
        pen = np.asarray(pens)[_step_of(buf, k, v.ravel(), pens), k]
        infos = [{PENALTY_KEY: float(p) if relabel_penalty else 0.0} for p in pen]
        want = task.compute_reward(b.next_obs[:, k, B - nv:, 0:2].reshape(-1, 2), g.reshape(-1, 2), infos)
        np.testing.assert_array_equal(b.rew[:, k, B - nv:, 0].ravel(), want.astype(np.float32))
        # real rows: stored reward and done (every reach end is terminal); virtual dones
        np.testing.assert_array_equal(b.rew[:, k, :B - nv, 0], buf.rew[k, idx[:, k, :B - nv]])
        np.testing.assert_array_equal(b.done[:, k, :B - nv, 0], buf.done[k, idx[:, k, :B - nv]])
        virtual_done = b.done[:, k, B - nv:, 0]
        assert (virtual_done == 0).all() if sb2_compat else np.array_equal(virtual_done, buf.done[k, v])
    assert buf.done.sum(axis=1).min() >= 5  # reach ends are stored as terminal


def _step_of(buf: BatchedReplayBuffer, k: int, rows: np.ndarray, pens: list[np.ndarray]) -> np.ndarray:
    """Env step that wrote each buffer row (the ring holds the last ``capacity`` steps)."""
    n = len(pens)
    first = n - buf.capacity if buf.full else 0
    return first + (rows - buf.pos) % buf.capacity if buf.full else rows


def test_her_buffer_overwrites_whole_episodes_and_real_reward() -> None:
    buf, task, _ = _filled_her_buffer(HerSpec(), capacity=260, steps=400)
    # 400 steps into 260 slots: the reach that started at 250 is cut by the ring and must be invalid
    assert buf.full and buf.pos == 400 - 260
    valid = buf.ep_length[0] > 0
    assert valid.sum() % 50 == 0 and not valid[buf.pos:buf.pos + 10].any()
    # stored real rewards = compute_reward(next_ag, dg, stored penalty)
    rows = np.flatnonzero(valid)
    want = task.compute_reward(buf.next_obs[0, rows, 0:2], buf.next_obs[0, rows, 2:4],
                               [{PENALTY_KEY: float(p)} for p in buf.penalty[0, rows]])
    np.testing.assert_allclose(buf.rew[0, rows], want, atol=1e-6)


def test_plain_buffer_uniform() -> None:
    buf = BatchedReplayBuffer(2, 50)
    for i in range(30):
        z = np.full((2, 8), i, np.float32)
        buf.add(z, z + 1, np.zeros((2, 6), np.float32), np.full(2, i, np.float32), np.zeros(2, bool),
                np.full(2, i % 10 == 9))
    b = buf.sample([np.random.default_rng(0), np.random.default_rng(1)], 2, 64)
    assert b.obs.shape == (2, 2, 64, 8) and b.obs.max() <= 29 and len(np.unique(b.obs[..., 0])) > 20
    np.testing.assert_array_equal(b.rew[..., 0], b.obs[..., 0])
    np.testing.assert_array_equal(b.done[..., 0], (b.obs[..., 0] % 10 == 9).astype(np.float32))


# --- seeds and the loop --------------------------------------------------------------------------
@pytest.mark.parametrize("algo, her", [("td3", "true"), ("ddpg", "false")])
def test_seed_independent_of_batch(algo: str, her: str) -> None:
    """Seed 3 trained alone (K = 1), beside one seed, or beside seven: bit-identical."""
    cfg = smoke(f"algo={algo}", f"her={her}")
    runs = []
    for seeds in ([3], [0, 3], [3, 5, 6, 7, 8, 9, 10, 11]):
        tr = BatchedTrainer([replace(cfg, seed=s) for s in seeds])
        tr.learn(400)
        runs.append((tr, seeds.index(3)))
    (a, ka) = runs[0]
    for b, kb in runs[1:]:
        assert a.learner.n_updates == b.learner.n_updates > 0
        for n, v in a.policy.state_dict().items():
            assert th.equal(v[ka], b.policy.state_dict()[n][kb]), (b.n_seeds, n)
        for net in ("actor", "critic"):
            sa, sb = a.learner.seed_adam_state(ka)[net], b.learner.seed_adam_state(kb)[net]
            assert all(th.equal(x, y) for mx, my in zip(sa["moments"], sb["moments"]) for x, y in zip(mx, my))
        np.testing.assert_array_equal(a.buffer.obs[ka], b.buffer.obs[kb])
        np.testing.assert_array_equal(a.obs[ka], b.obs[kb])
        ea, eb = a.evaluate(3, [eval_seed(3)]), b.evaluate(3, [eval_seed(s) for s in b.seeds])
        pd.testing.assert_frame_equal(ea[0], eb[kb])


def test_exploration_and_warmup() -> None:
    tr = BatchedTrainer([replace(smoke("algo=td3"), seed=s) for s in range(8)])
    tr.learn(100)  # TD3 warm-up: uniform actions, no training yet
    assert tr.learner.n_updates == 0
    tr.learn(200)
    assert tr.learner.n_updates == 100  # first training after step 200, as SB3 (num_timesteps > 100)
    acts = tr.buffer.act[:, 100:200]
    # steps 100..199 acted with the initial actor (no update yet): a fresh trainer's actor
    fresh = BatchedTrainer([replace(smoke("algo=td3"), seed=s) for s in range(8)])
    with th.no_grad():
        greedy = fresh.policy.actor(th.from_numpy(tr.buffer.obs[:, 100:200])).numpy()
    random_share = float(np.mean(np.abs(acts - greedy).max(axis=2) > 1e-5))
    assert abs(random_share - 0.3) < 0.06, random_share
    with th.no_grad():
        greedy0 = fresh.policy.actor(th.from_numpy(tr.buffer.obs[:, :100])).numpy()
    assert np.all(np.abs(tr.buffer.act[:, :100] - greedy0).max(axis=2) > 1e-5)  # warm-up: all uniform


def _run(tmp: Path, algo: str, her: str, seeds: list[int]) -> tuple[list[Config], list[Path]]:
    cfg = smoke(f"algo={algo}", f"her={her}", f"out_root={tmp}", "backend=batched")
    cfgs = [replace(cfg, seed=s) for s in seeds]
    return cfgs, [layout.run_dir(tmp, run_key(c)) for c in cfgs]


def test_train_condition_artifacts_and_skip(tmp_path: Path) -> None:
    cfgs, dirs = _run(tmp_path, "td3", "true", [0, 1])
    results = train_condition(cfgs, dirs)
    for c, rd, res in zip(cfgs, dirs, results):
        for name in (layout.CONFIG_FILE, layout.VERSIONS_FILE, layout.CURVE_FILE, layout.MODEL_FILE,
                     layout.EVAL_LOG_FILE, layout.DONE_FILE, layout.TRAIN_LOG_FILE):
            assert (rd / name).is_file(), name
        assert not (rd / layout.CHECKPOINT_DIR).exists()
        done = json.loads((rd / layout.DONE_FILE).read_text())
        assert done["config_hash"] == config_hash(c) == res["config_hash"] and done["backend"] == "batched"
        assert (rd / layout.DONE_FILE).stat().st_mtime_ns >= max(
            p.stat().st_mtime_ns for p in rd.iterdir() if p.name != layout.DONE_FILE)
        curve = pd.read_csv(rd / layout.CURVE_FILE)
        assert list(curve.columns) == ["step", "sim_minutes", "n_reaches", "fraction_success", "ttt_median",
                                       "ttt_q25", "ttt_q75", "mean_return", "wall_s", "cpu_s"]
        assert curve["step"].tolist() == [0, 200, 400]
        rlog = read_reach_log(rd / layout.EVAL_LOG_FILE)
        assert len(rlog.reaches) == c.profile.n_eval_reaches and len(rlog.steps) == c.profile.n_eval_reaches * 51
        assert rlog.reaches["success"].mean() == curve["fraction_success"].iloc[-1]
        rerun, logged = replay_final_eval(rd, c)  # the saved SB3 model reproduces the final evaluation
        assert rerun["return"].mean() == pytest.approx(curve["mean_return"].iloc[-1], abs=1e-9)
        np.testing.assert_array_equal(rerun["success"].to_numpy(), logged["success"].to_numpy())
    before = {p: p.stat().st_mtime_ns for rd in dirs for p in rd.iterdir()}
    assert train_condition(cfgs, dirs)[0]["config_hash"] == results[0]["config_hash"]  # skipped
    assert before == {p: p.stat().st_mtime_ns for rd in dirs for p in rd.iterdir()}


def test_resume_equals_uninterrupted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import armrepro.runs.driver as bt

    cfgs, dirs = _run(tmp_path / "a", "ddpg", "true", [0, 1])
    train_condition(cfgs, dirs)
    cfgs_b, dirs_b = _run(tmp_path / "b", "ddpg", "true", [0, 1])
    original = bt._save_checkpoints

    def crash_after_checkpoint(trainer: Any, *args: Any, **kw: Any) -> None:
        original(trainer, *args, **kw)
        if trainer.num_timesteps == 200:
            raise KeyboardInterrupt("simulated crash")

    monkeypatch.setattr(bt, "_save_checkpoints", crash_after_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        train_condition(cfgs_b, dirs_b)
    assert all((d / layout.CHECKPOINT_DIR / "step_000000200").is_dir() for d in dirs_b)
    monkeypatch.setattr(bt, "_save_checkpoints", original)
    train_condition(cfgs_b, dirs_b)
    for da, db in zip(dirs, dirs_b):
        pd.testing.assert_frame_equal(curve_without_timing(da), curve_without_timing(db))
        ma, mb = load_controller(da), load_controller(db)
        for (n, va), vb in zip(ma.policy.state_dict().items(), mb.policy.state_dict().values()):
            assert th.equal(va, vb), n


def test_sb2_ddpg_actor_gradient_order_option() -> None:
    cfg = smoke("algo=ddpg")
    conf = update_conf_from_config(cfg)
    batch = [th.as_tensor(x) for x in _fake_batches(np.random.default_rng(2), 1, 2, 64)[0]]

    def actor_after(conf_: Any) -> dict[str, th.Tensor]:
        pol = StackedPolicy(2, spec_from_config(cfg))
        pol.init_weights([th.Generator().manual_seed(s) for s in (0, 1)])
        BatchedLearner(pol, conf_).update(*batch)
        return {n: v.clone() for n, v in pol.actor.state_dict().items()}

    sb2 = actor_after(replace(conf, actor_grad_before_critic_step=True))
    frozen_critic = actor_after(replace(conf, critic_lr=0.0))  # SB3 order, but the critic step is a no-op
    sb3 = actor_after(conf)
    for n in sb2:
        assert th.equal(sb2[n], frozen_critic[n]), n
    assert any(not th.equal(sb2[n], sb3[n]) for n in sb2)


# --- action noise (reading action-noise) -----------------------------------------------------------
def test_action_noise_on_the_policy_steps_only_and_resumable() -> None:
    cfg = smoke("algo=td3", "algo.action_noise_std=0.2")
    tr = BatchedTrainer([replace(cfg, seed=s) for s in range(8)])
    tr.learn(100)  # warm-up: uniform actions, no noise drawn
    snap = [tr.seed_state(k) for k in range(8)]
    tr.learn(200)  # steps 100..199 act with the initial actor
    fresh = BatchedTrainer([replace(cfg, seed=s) for s in range(8)])
    with th.no_grad():
        greedy = fresh.policy.actor(th.from_numpy(tr.buffer.obs[:, 100:200])).numpy()
    plain = BatchedTrainer([replace(smoke("algo=td3"), seed=s) for s in range(8)])  # the same seeds, no noise
    plain.learn(200)
    with th.no_grad():
        greedy_plain = fresh.policy.actor(th.from_numpy(plain.buffer.obs[:, 100:200])).numpy()
    policy_step = np.abs(plain.buffer.act[:, 100:200] - greedy_plain).max(axis=2) < 1e-5  # not the uniform 30 %
    assert 0.6 < policy_step.mean() < 0.8
    acts = tr.buffer.act[:, 100:200]
    np.testing.assert_array_equal(acts[~policy_step], plain.buffer.act[:, 100:200][~policy_step])
    inner = policy_step[..., None] & (np.abs(greedy) < 0.4)  # away from the clip at +-1
    noise = (acts - greedy)[inner]
    assert noise.std() == pytest.approx(0.2, rel=0.05) and abs(noise.mean()) < 0.02
    # a trainer restored from the step-100 state draws the same noise
    back = BatchedTrainer([replace(cfg, seed=s) for s in range(8)])
    back.load_seed_states(snap)
    back.learn(200)
    np.testing.assert_array_equal(back.buffer.act, tr.buffer.act)


def test_sb3_model_gets_normal_action_noise_only_when_set() -> None:
    from stable_baselines3.common.noise import NormalActionNoise

    from armrepro.rl.build import action_noise, model_kwargs

    assert model_kwargs(smoke("algo=ddpg"))["action_noise"] is None and action_noise(0.0) is None
    noise = model_kwargs(smoke("algo=ddpg", "algo.action_noise_std=0.2"))["action_noise"]
    assert type(noise) is NormalActionNoise and np.all(noise._sigma == 0.2) and np.all(noise._mu == 0.0)


# --- reading eval-from-training -------------------------------------------------------------------
def test_evaluation_from_a_given_start_keeps_the_seeded_targets() -> None:
    from armrepro.demo.joint_controller import JointSpaceController

    env = ArmReachEnv()
    seeded = run_reaches(JointSpaceController(env), env, 4, 7)
    start = np.concatenate([np.radians([139.0, 2.0]), [0.5, -0.5], np.full(6, 0.2)])  # near the stops, moving
    env2 = ArmReachEnv()
    moved = run_reaches(JointSpaceController(env2), env2, 4, 7, start_state=start)
    np.testing.assert_array_equal(moved[["start_q1", "start_q2"]].iloc[0], start[:2])
    for c in ("target_q1", "target_q2"):  # the same target sequence as the seeded evaluation
        np.testing.assert_array_equal(moved[c], seeded[c])
    assert seeded["start_q1"].iloc[0] != moved["start_q1"].iloc[0]
    # the batched path gives the same reaches, seed by seed
    cfg = smoke("algo=td3")
    models = sb3_models(cfg, [0, 1])
    pol = stacked_from(cfg, models)

    def policy(flat: np.ndarray) -> np.ndarray:
        return unscale_action(pol.predict(flat[:, None, :], exact=True)[:, 0])

    starts = np.stack([start, np.concatenate([np.radians([30.0, 150.0]), np.zeros(8)])])
    seeds = [eval_seed(0), eval_seed(1)]
    tables = run_reaches_batched(policy, env_kwargs(cfg), 3, seeds, None, starts)
    for k, s in enumerate(seeds):
        to_sb3(pol, k, models[k])
        ref = run_reaches(lambda o, m=models[k]: m.predict(o, deterministic=True)[0], ArmReachEnv(**env_kwargs(cfg)),
                          3, s, start_state=starts[k])
        pd.testing.assert_frame_equal(tables[k], ref, check_exact=True)


@pytest.mark.parametrize("backend", ["batched", "sb3"])
def test_eval_from_training_starts_each_evaluation_at_the_training_arm(tmp_path: Path, backend: str) -> None:
    from armrepro.study.spec import RunSpec
    from armrepro.stages.inputs import start_state

    cfg = smoke("algo=td3", "her=true", f"out_root={tmp_path}", f"backend={backend}", "reading=eval-from-training")
    rd = layout.run_dir(tmp_path, run_key(cfg))
    train_condition([cfg], [rd])
    x_end = start_state(dataclasses.replace(RunSpec.of(cfg), run_dir=rd))  # the training arm at the end
    log = read_reach_log(rd / layout.EVAL_LOG_FILE)
    first = log.steps[(log.steps["reach"] == 0) & (log.steps["step"] == 0)].iloc[0]
    np.testing.assert_allclose([first["q1"], first["q2"]], x_end[:2], rtol=0, atol=1e-6)  # logged as float32
    # the seeded default starts elsewhere, on the same targets
    seeded = run_reaches(lambda o: np.zeros(6), ArmReachEnv(**env_kwargs(cfg)), 1, eval_seed(cfg.seed))
    assert abs(seeded["start_q1"].iloc[0] - x_end[0]) > 1e-6 or abs(seeded["start_q2"].iloc[0] - x_end[1]) > 1e-6
