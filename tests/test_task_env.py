"""ArmReachEnv: Gymnasium/SB3 contracts, reward, reach continuity, seeding, target statistics."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

from armrepro.arm import endpoint
from armrepro.demo.joint_controller import JointSpaceController
from armrepro.task import ENV_ID, ArmReachEnv, EnvConf
from armrepro.task.protocol import reach_outcome


def rollout(env, n_reaches, rng, first_seed=None):
    """Run reaches with random excitations; returns per-step records."""
    recs = []
    obs, _ = env.reset(seed=first_seed)
    for _ in range(n_reaches):
        done = False
        while not done:
            u = rng.uniform(0, 1, 6).astype(np.float32)
            nxt, r, term, trunc, info = env.step(u)
            recs.append((obs, u, r, nxt, info, term, trunc))
            obs, done = nxt, term or trunc
        obs, _ = env.reset()
    return recs


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(gym.make(ENV_ID).unwrapped)


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(ArmReachEnv(), warn=False)


def test_spaces_and_observation_content():
    env = ArmReachEnv()
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    assert env.action_space.shape == (6,) and env.action_space.low.min() == 0.0
    assert env.action_space.high.max() == 1.0
    obs, *_ = env.step(np.ones(6, dtype=np.float32))
    x = env.state
    np.testing.assert_allclose(obs["observation"], x[:4], rtol=1e-6)  # q, dq only: no activations
    np.testing.assert_allclose(obs["achieved_goal"], x[:2], rtol=1e-6)
    np.testing.assert_array_equal(obs["desired_goal"], env.goal)
    assert obs["observation"].dtype == np.float32


def test_goals_in_range_and_success_region_uses_endpoints():
    env = ArmReachEnv()
    env.reset(seed=1)
    goals = []
    for _ in range(2000):
        env.reset()
        goals.append(env.goal)
    goals = np.array(goals)
    assert goals.min() >= math.radians(20) - 1e-6 and goals.max() <= math.radians(90) + 1e-6
    # consecutive targets are independent draws: 27 +- 17 cm apart
    d = np.linalg.norm(np.diff(endpoint(env.params, goals), axis=0), axis=1)
    assert d.mean() == pytest.approx(0.27, abs=0.012) and d.std() == pytest.approx(0.17, abs=0.012)


def test_reward_terms_and_readings():
    env = ArmReachEnv()
    q = np.radians([55.0, 55.0])
    state = np.concatenate([q, np.zeros(8)])
    env.reset(seed=0, options={"state": state, "goal": q})  # target under the hand
    u = np.zeros(6, dtype=np.float32)
    u[0] = 0.6
    u[3] = 0.8
    _, r, *_ , info = env.step(u)
    assert info["in_target"]
    assert info["activation_penalty"] == pytest.approx(-0.245 * 1.0)
    assert r == pytest.approx(-0.1 + 1.0 - 0.245)
    env2 = ArmReachEnv(EnvConf(reward_mode="replace"))
    env2.reset(seed=0, options={"state": state, "goal": q})
    assert env2.step(u)[1] == pytest.approx(1.0 - 0.245)
    env3 = ArmReachEnv(EnvConf(step_reward=-0.2, target_reward=2.0, activation_weight=0.0))
    env3.reset(seed=0, options={"state": state, "goal": np.radians([90.0, 90.0])})
    _, r3, *_, info3 = env3.step(u)
    assert not info3["in_target"] and r3 == pytest.approx(-0.2)
    # excitations outside [0, 1] are clipped before they act or are penalised
    env.reset(options={"state": state, "goal": q})
    assert env.step(np.full(6, 2.0, dtype=np.float32))[4]["activation_penalty"] == pytest.approx(
        -0.245 * math.sqrt(6))


def test_entry_reading_pays_the_first_entry_of_a_reach_once():
    env = ArmReachEnv(EnvConf(reward_mode="entry"))
    # flags[0] is the start posture; each later flag is one step: the reward of step k sees flags[:k+1]
    out_in = [False, False, True, True, False, True, True]
    assert [env.step_base_reward(out_in[:k + 1]) for k in range(1, 7)] == pytest.approx(
        [-0.1, 0.9, -0.1, -0.1, -0.1, -0.1])  # entered at step 2; re-entering at step 5 pays nothing
    start_in = [True, True, False, True]
    assert [env.step_base_reward(start_in[:k + 1]) for k in range(1, 4)] == pytest.approx(
        [-0.1, -0.1, 0.9])  # starting inside is not an entry; leaving and coming back is
    assert env.step_base_reward([False] * 51) == pytest.approx(-0.1)
    # a goal pair cannot see the history: relabelling (compute_reward) gets the additive reward
    assert env.base_reward(np.array([True, False])) == pytest.approx([0.9, -0.1])
    for mode, inside in (("additive", 0.9), ("replace", 1.0)):  # the other readings reward the state
        e = ArmReachEnv(EnvConf(reward_mode=mode))
        assert [e.step_base_reward(out_in[:k + 1]) for k in range(1, 7)] == pytest.approx(
            [-0.1, inside, inside, -0.1, inside, inside])


def test_entry_reading_in_the_env_step():
    env = ArmReachEnv(EnvConf(reward_mode="entry", activation_weight=0.0))
    q = np.radians([55.0, 55.0])
    near = np.radians([55.0, 52.0])  # hand about 2 cm from the target centre: inside
    env.reset(seed=0, options={"state": np.concatenate([q, np.zeros(8)]), "goal": near})
    assert env._flags[0]
    rewards = [env.step(np.zeros(6, dtype=np.float32))[1] for _ in range(3)]
    assert rewards == pytest.approx([-0.1] * 3)  # it started inside and stays: no entry
    far = np.concatenate([np.radians([30.0, 30.0]), np.zeros(8)])
    env.reset(options={"state": far, "goal": q})
    reach = JointSpaceController(env)  # the fixed reach controller: it gets there
    flags, rewards = [env._flags[0]], []
    for _ in range(50):
        obs, r, term, trunc, info = env.step(reach(None))
        flags.append(info["in_target"])
        rewards.append(r)
    assert not flags[0] and info["is_success"]
    first = next(k for k in range(1, 51) if flags[k])
    assert rewards == pytest.approx([-0.1 + (1.0 if k == first else 0.0) for k in range(1, 51)])


def test_compute_reward_matches_step_reward_on_batches():
    rng = np.random.default_rng(0)
    for mode in ("additive", "replace"):
        env = ArmReachEnv(EnvConf(reward_mode=mode, target_radius=0.15))  # larger region: many inside steps
        recs = rollout(env, 20, rng, first_seed=3)
        ag = np.array([r[3]["achieved_goal"] for r in recs])
        dg = np.array([r[3]["desired_goal"] for r in recs])
        infos = [r[4] for r in recs]
        rewards = np.array([r[2] for r in recs])
        assert any(i["in_target"] for i in infos)
        np.testing.assert_array_equal(env.compute_reward(ag, dg, infos), rewards)
        np.testing.assert_array_equal(env.compute_reward(ag, dg, np.array(infos)), rewards)
        assert env.compute_reward(ag[0], dg[0], infos[0]) == rewards[0]
        # relabelled goals (HER): the achieved goal itself is always inside
        relabelled = env.compute_reward(ag, ag, infos)
        expected_inside = (-0.1 + 1.0) if mode == "additive" else 1.0
        np.testing.assert_allclose(relabelled, expected_inside + np.array([i["activation_penalty"] for i in infos]))


def test_compute_reward_requires_the_penalty():
    env = ArmReachEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="activation_penalty"):
        env.compute_reward(np.zeros((2, 2)), np.zeros((2, 2)), [{}, {}])
    with pytest.raises(ValueError, match="copy_info_dict"):
        env.compute_reward(np.zeros(2), np.zeros(2), None)


def test_reach_length_truncation_and_outcome_info():
    env = ArmReachEnv()
    env.reset(seed=0)
    flags = [None]
    for k in range(50):
        _, _, term, trunc, info = env.step(np.zeros(6, dtype=np.float32))
        flags.append(info["in_target"])
        assert not term
        assert trunc == (k == 49)
    assert {"is_success", "time_to_target"} <= set(info)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(6, dtype=np.float32))


def test_outcome_info_follows_protocol():
    """is_success / time_to_target at the end of each reach equal reach_outcome of the flags."""
    rng = np.random.default_rng(1)
    env = ArmReachEnv()
    env.reset(seed=5)
    outcomes = []
    for k in range(12):
        # every third reach gets its target under the hand and no excitation (held: success at 0 s)
        options = {"goal": env.state[:2]} if k % 3 == 0 else None
        _, info0 = env.reset(options=options)
        flags, done = [info0["in_target"]], False
        while not done:
            u = np.zeros(6) if k % 3 == 0 else rng.uniform(0, 1, 6)
            _, _, term, trunc, info = env.step(u)
            flags.append(info["in_target"])
            done = term or trunc
        assert len(flags) == 51
        success, ttt = reach_outcome(flags)
        assert info["is_success"] == success
        assert (math.isnan(ttt) and math.isnan(info["time_to_target"])) or ttt == info["time_to_target"]
        outcomes.append(success)
    assert all(outcomes[::3]) and not all(outcomes)


def test_terminate_on_success_option():
    q = np.radians([55.0, 55.0])
    env = ArmReachEnv(EnvConf(terminate_on_success=True))
    env.reset(seed=0, options={"state": np.concatenate([q, np.zeros(8)]), "goal": q})
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(6, dtype=np.float32))
        steps += 1
        if term or trunc:
            break
    assert term and info["is_success"] and info["time_to_target"] == 0.0
    assert steps == 5  # samples t = 0 .. 0.1 s


def test_arm_state_kept_across_resets():
    env = ArmReachEnv()
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([1, 0, 1, 0, 0, 0], dtype=np.float32))
    before = env.state
    goal_before = env.goal
    obs, _ = env.reset()
    np.testing.assert_array_equal(env.state, before)  # velocities and activations too
    np.testing.assert_allclose(obs["observation"], before[:4], rtol=1e-6)
    assert not np.array_equal(env.goal, goal_before)
    # explicit hard reset: a rest posture from the goal distribution
    env.reset(options={"hard": True})
    x = env.state
    assert np.all(x[2:] == 0) and np.all((x[:2] >= math.radians(20)) & (x[:2] <= math.radians(90)))


def test_seeding_reproduces_targets_and_trajectory():
    def trace(seed):
        env, rng = ArmReachEnv(), np.random.default_rng(7)
        recs = rollout(env, 3, rng, first_seed=seed)
        return np.array([np.concatenate([r[3]["observation"], r[3]["desired_goal"]]) for r in recs])

    a, b, c = trace(11), trace(11), trace(12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # reset(seed=...) restarts the sequence on the same instance too
    env = ArmReachEnv()
    env.reset(seed=4)
    g1 = [env.reset()[0]["desired_goal"] for _ in range(3)]
    env.reset(seed=4)
    g2 = [env.reset()[0]["desired_goal"] for _ in range(3)]
    np.testing.assert_array_equal(g1, g2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"reward_mode": "instead"}, "reward_mode"),
        ({"target_radius": 0.0}, "target_radius"),
        ({"n_sub": 0}, "n_sub"),
        ({"timeout": 1.01}, "timeout"),
        ({"dwell": 1.2}, "dwell"),
        ({"goal_low": -0.5}, "goal range"),
        ({"strength": -1.0}, "strength"),
    ],
)
def test_invalid_env_arguments(kwargs, match):
    strength = kwargs.pop("strength", 1.0)
    with pytest.raises(ValueError, match=match):
        ArmReachEnv(EnvConf(**kwargs), strength=strength)


def test_invalid_reset_options_and_actions():
    env = ArmReachEnv()
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"hardd": True})
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": np.zeros(4)})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(6, np.nan))


def test_strength_scales_forces():
    assert ArmReachEnv(strength=0.5).params.f_max_scaled[0] == pytest.approx(0.5 * 2044.65 / 3)


def test_env_settings_have_one_source() -> None:
    """``ArmReachEnv()`` uses ``EnvConf()`` (the config's defaults); gym.make builds the same env."""
    env = ArmReachEnv()
    assert env.config == EnvConf()
    made = gym.make(ENV_ID).unwrapped
    assert made.config == EnvConf() and made.target_radius == EnvConf().target_radius
