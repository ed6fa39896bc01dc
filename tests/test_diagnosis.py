"""The DDPG-HER failure diagnosis: its numerics on hand-computable inputs, and the command line's one-line errors."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from armrepro.analysis.behaviour import BehaviourRule
from armrepro.diagnosis import curves as cv
from armrepro.diagnosis import numerics as nm
from armrepro.diagnosis.__main__ import main


# --- saturation ---------------------------------------------------------------------------------------
def test_saturation_rule_is_the_behaviour_stages() -> None:
    b = BehaviourRule()
    assert (nm.SAT_LOW, nm.SAT_HIGH) == (b.saturated_low, b.saturated_high)


def test_saturation_share_of_crafted_actions() -> None:
    # excitations 0.0, 0.04, 0.5, 0.96, 1.0, 0.94 -> saturated: yes, yes, no, yes, yes, no
    e = np.array([[0.0, 0.04, 0.5, 0.96, 1.0, 0.94]])
    sat = nm.saturated(2 * e - 1)
    assert sat.tolist() == [[True, True, False, True, True, False]]
    assert sat.mean() == pytest.approx(4 / 6)


def test_chance_levels_and_random_step_removal() -> None:
    p, p_all = nm.chance_saturation(6)
    assert p == pytest.approx(0.10) and p_all == pytest.approx(1e-6)
    # a policy saturated on every command, 30 % uniform random steps: 0.7 * 1 + 0.3 * 0.1 = 0.73 in the buffer
    assert nm.buffer_share(1.0, 0.3, p) == pytest.approx(0.73)
    assert nm.policy_share(0.73, 0.3, p) == pytest.approx(1.0)
    assert nm.policy_share(0.1, 0.3, p) == pytest.approx(0.1)  # a random-looking policy stays at chance


def test_tanh_gradient_factor() -> None:
    u = np.array([0.0, math.atanh(0.5), 5.0, 9.0, 9.1, 20.0], dtype=np.float32)
    f = nm.tanh_grad_factor(u, np.float32)
    assert f[0] == 1.0
    assert f[1] == pytest.approx(0.75, rel=1e-6)  # 1 - 0.5^2
    assert f[2] == pytest.approx(4 / (math.exp(5) + math.exp(-5)) ** 2, rel=1e-3)
    assert f[3] > 0 and f[4] == 0 and f[5] == 0  # float32 tanh is exactly 1 beyond 13 ln 2 = 9.011
    assert 9.0 < nm.TANH_F32_ZERO_GRAD < 9.1
    # the exact log10 does not round to 0: sech(20)^2 = 4 e^-40 (1 + e^-40)^-2
    assert nm.log10_tanh_grad(np.array([20.0]))[0] == pytest.approx(math.log10(4) - 40 / math.log(10))


def _nets() -> nm.Nets:
    # actor: u = 2 * obs[0] - obs[1] (one hidden ReLU unit each way); critic (SB2 layout): Q = 3 a0 - 2 a1 + relu(obs0)
    f32 = np.float32
    actor = [(np.array([[1, 0], [0, 1]], f32), np.zeros(2, f32)), (np.array([[2, -1], [2, -1]], f32), np.zeros(2, f32))]
    head = (np.array([[1, 0]], f32), np.zeros(1, f32))  # h = relu(obs0)
    tail = (np.array([[1, 3, -2]], f32), np.array([10.0], f32))  # z = h + 3 a0 - 2 a1 + 10 (> 0 here)
    out = (np.array([[1]], f32), np.zeros(1, f32))
    return nm.Nets(actor, [head, tail, out], True, None)


def test_critic_action_gradient_and_what_tanh_passes() -> None:
    nets = _nets()
    obs = np.array([[1.0, 0.5], [30.0, 0.0]], dtype=np.float32)
    u = nm.pre_tanh(nets, obs)
    assert u[:, 0].tolist() == [1.5, 60.0]
    q, dq = nm.q_and_action_grad(nets, obs, np.tanh(u))
    assert dq.tolist() == [[3.0, -2.0], [3.0, -2.0]]
    assert q[0] == pytest.approx(1 + 3 * math.tanh(1.5) - 2 * math.tanh(1.5) + 10, rel=1e-6)
    a = np.tanh(u)
    assert nm.inward(a, dq).tolist() == [[False, True], [False, True]]  # at +1, dQ/da > 0 points outward
    # the second row is saturated (u = 60): nothing passes tanh there; the first passes 3 (1 - tanh(1.5)^2)
    passed = dq * nm.tanh_grad_factor(u)
    assert passed[1].tolist() == [0.0, 0.0]
    assert passed[0, 0] == pytest.approx(3 * (1 - math.tanh(1.5) ** 2), rel=1e-6)
    assert nm.actor_output_grad_norm(nets, obs[1:]) == 0.0
    assert nm.actor_output_grad_norm(nets, obs[:1]) > 0.0


# --- HER relabelling ------------------------------------------------------------------------------------
def test_future_goal_range_is_sb2s() -> None:
    assert nm.future_goal_range(0, 5) == (0, 4)  # s_1 .. s_4 (next achieved goals of steps 0..3), never s_5
    assert nm.future_goal_range(3, 5) == (3, 4)
    assert nm.future_goal_range(4, 5) == (4, 5)  # the last transition falls back to s_T


def test_relabelled_reward_of_a_crafted_episode() -> None:
    # a 4-step episode on a line: next achieved goals 0, 0, 1, 1; "inside" means equal
    ag = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])

    def inside(a: np.ndarray, g: np.ndarray) -> np.ndarray:
        return np.all(np.isclose(a, g), axis=-1)

    share, per_t = nm.relabel_inside_share(ag, inside)
    # t=0: goals j in {0,1,2} -> 0,0,1 -> 2/3; t=1: {1,2} -> 1/2; t=2: {2} -> 1; t=3: {3} -> 1
    assert per_t.tolist() == pytest.approx([2 / 3, 1 / 2, 1.0, 1.0])
    assert share == pytest.approx((2 / 3 + 1 / 2 + 1 + 1) / 4)
    # the additive reward, without the activation penalty (her.relabel_penalty=false): -0.1 + 1 * share
    assert nm.relabel_reward(share, -0.1, 1.0) == pytest.approx(-0.1 + share)
    assert nm.relabel_reward(1.0, -0.1, 1.0, penalty=-0.245) == pytest.approx(0.655)


def test_relabel_inside_share_uses_the_tasks_reward() -> None:
    from armrepro.config import compose_config, env_kwargs
    from armrepro.task import ArmReachEnv

    env = ArmReachEnv(**env_kwargs(compose_config(["algo=ddpg", "her=true"])))
    still = np.tile([[1.0, 1.0]], (6, 1))  # a hand that does not move: every relabel is a success
    share, _ = nm.relabel_inside_share(still, lambda a, g: env.compute_reward(a, g, [{"activation_penalty": 0.0}] * len(a)) > 0)
    assert share == 1.0
    far = np.array([[0.4, 0.4]] * 3 + [[1.5, 1.5]] * 3)  # moves once, far: t=0..2 see 1/5.. of goals at the far end
    share, per_t = nm.relabel_inside_share(far, lambda a, g: env.compute_reward(a, g, [{"activation_penalty": 0.0}] * len(a)) > 0)
    assert per_t[0] == pytest.approx(3 / 5) and per_t[2] == pytest.approx(1 / 3) and per_t[5] == 1.0


def test_episodes_of_a_wrapped_buffer() -> None:
    # capacity 6, next write at 2, full: rows 2..5 then 0..1 in time; episodes 2-3-4 and 5-0-1 (wrapping)
    ep_start = np.array([5, 5, 2, 2, 2, 5])
    ep_length = np.array([3, 3, 3, 3, 3, 3])
    order = nm.chronological(6, 2, True)
    assert order.tolist() == [2, 3, 4, 5, 0, 1]
    eps = nm.episodes(ep_start, ep_length, order)
    assert [e.tolist() for e in eps] == [[2, 3, 4], [5, 0, 1]]


# --- onset ------------------------------------------------------------------------------------------------
def test_sustained_onset_of_a_crafted_series() -> None:
    assert nm.sustained_onset([False, True, False, True, True]) == 3
    assert nm.sustained_onset([True, True]) == 0
    assert nm.sustained_onset([True, False]) is None
    assert nm.sustained_onset([]) is None
    assert nm.first_true([False, False, True, False]) == 2


def test_onset_of_a_crafted_action_series() -> None:
    # 20 episodes of 50 steps; the policy saturates from episode 12 on, 30 % of steps uniform random throughout
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.5, 0.5, size=(1000, 6))
    acts[600:] = np.where(np.arange(6) % 2 == 0, 1.0, -1.0)
    random = rng.random(1000) < 0.3
    acts[random] = rng.uniform(-1, 1, size=(random.sum(), 6))
    all_sat = nm.saturated(acts).all(axis=1)
    per_ep = all_sat.reshape(20, 50).mean(axis=1)
    assert nm.sustained_onset(per_ep >= 0.5) == 12


def test_bounds_pattern_of_evaluation_returns() -> None:
    # 50 steps of -0.1 - 0.245 sqrt(k): k = 1 -> -17.25, 4 -> -29.5; all off -> -5
    assert nm.bounds_return(1, 50, -0.1, 0.245) == pytest.approx(-17.25)
    assert nm.bounds_pattern(-17.25, 50, -0.1, 0.245) == 1
    assert nm.bounds_pattern(-29.4985, 50, -0.1, 0.245) == 4
    assert nm.bounds_pattern(-5.0, 50, -0.1, 0.245) == 0
    assert nm.bounds_pattern(-20.0, 50, -0.1, 0.245) is None
    assert nm.bounds_pattern(-17.25 + 0.01, 50, -0.1, 0.245) is None  # one step inside in 100 reaches: not "never"
    c = pd.DataFrame({"algo": "ddpg", "her": True, "strength": 1.0, "seed": [0, 0, 0, 1, 1, 1],
                      "step": [0, 1, 2] * 2, "sim_minutes": [0, 5, 10] * 2,
                      "mean_return": [-14.0, -17.25, -17.25, -14.0, -22.3241, 20.0],
                      "fraction_success": [0.1, 0.0, 0.0, 0.1, 0.0, 1.0]})
    m = cv.mark(c, 50, -0.1, 0.245)
    runs = cv.per_run(m, "x").set_index("seed")
    assert runs.loc[0, "on_bounds_from_step"] == 1 and not runs.loc[0, "trained"]
    assert pd.isna(runs.loc[1, "on_bounds_from_step"]) and runs.loc[1, "first_on_bounds_step"] == 1
    share = cv.share_over_training(m, "x")
    assert share[(share.group == "all") & (share.step == 1)]["share_on_bounds"].item() == 1.0
    assert share[(share.group == "trained") & (share.step == 2)]["share_on_bounds"].item() == 0.0


def test_hand_motion() -> None:
    xy = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 0.0]])
    assert nm.path_length(xy) == 10.0 and nm.excursion(xy) == 5.0


# --- command line -----------------------------------------------------------------------------------------
def test_cli_missing_directory_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such file or directory" in err[0]


def test_cli_refuses_a_run_that_is_not_ddpg_her(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from omegaconf import OmegaConf

    from armrepro.config import compose_config

    run = tmp_path / "algo=td3" / "her=True" / "strength=1.0" / "seed=0"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(compose_config(["algo=td3", "her=true"]))))
    (run / "done.json").write_text("{}")
    (run / "learning_curve.csv").write_text("step,fraction_success,mean_return\n0,0,0\n")
    assert main([str(run), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a DDPG-HER run (algo=td3" in err[0]


def test_cli_reports_a_missing_final_state(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from omegaconf import OmegaConf

    from armrepro.config import compose_config

    run = tmp_path / "seed=0"
    run.mkdir()
    (run / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(compose_config(["algo=ddpg", "her=true"]))))
    (run / "done.json").write_text("{}")
    (run / "learning_curve.csv").write_text("step,fraction_success,mean_return\n0,0,0\n")
    assert main([str(tmp_path), "--out", str(tmp_path / "o")]) == 1  # a condition dir: its seed=* children
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no final_state/seed_state.pt (batched backend)" in err[0]


def test_cli_help_runs() -> None:
    r = subprocess.run([sys.executable, "-m", "armrepro.diagnosis", "--help"], capture_output=True, text=True, check=False)
    assert r.returncode == 0 and "--out" in r.stdout


# --- published facts ---------------------------------------------------------------------------------------
def test_facts_of_a_crafted_runs_table() -> None:
    from armrepro.diagnosis import facts

    runs = pd.DataFrame({
        "trained": [False, False, True], "evals_on_bounds": [6, 5, 0],
        "real_pre_tanh_abs_median": [20.0, 22.0, 5.0], "real_zero_grad_share": [1.0, 0.9, 0.3],
        "real_dq_da_abs_median_at_bounds": [0.07, 0.09, 0.13], "real_dq_da_inward_share_at_bounds": [0.6, 0.7, 0.3],
        "real_tanh_factor_log10_median": [-17.0, -18.0, -4.0], "relabel_inside_share": [0.9, 1.0, 0.8],
        "real_inside_share": [0.0, 0.0, 0.7], "achieved_in_goal_box_share": [0.0, 0.0, 0.86],
        "on_a_stop_share": [0.7, 0.9, 0.0], "policy_sat_share": [1.0, 1.0, 0.7],
        "real_actor_out_grad_norm": [0.0, 0.1, 0.5], "relabelled_actor_out_grad_norm": [0.0, 0.0, 0.4]})
    f = facts.run_facts(runs)
    assert f["diagnosis.runs"] == "2/3"
    assert f["diagnosis.failed.pre_tanh"] == "21" and f["diagnosis.trained.pre_tanh"] == "5"
    assert f["diagnosis.failed.frozen"] == "1/2" and f["diagnosis.failed.ever_on_bounds"] == "2/2"
    assert f["diagnosis.failed.zero_grad"] == "0.95"
