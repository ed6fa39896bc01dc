"""ONNX export of the actor: onnxruntime == torch, sidecar layout == the environment, CLI errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

import torch  # noqa: E402

from armrepro.arm.params import MUSCLE_NAMES  # noqa: E402
from armrepro.config import env_kwargs  # noqa: E402
from armrepro.controllers.export import (  # noqa: E402
    DEFAULT_ONNX_FILE, INPUT_NAME, OUTPUT_NAME, OnnxActor, export_actor, flatten_observation, load_sidecar,
    main, random_observations, sidecar_path, torch_actor,
)
from armrepro.runs import layout, load_controller, load_run_config  # noqa: E402
from armrepro.task import ArmReachEnv  # noqa: E402

ALGOS = ("ddpg", "td3")
N = 1000
TOL = 1e-5


@pytest.fixture(scope="module")
def runs(smoke_her_runs: dict[str, Path]) -> dict[str, Path]:
    return {algo: smoke_her_runs[algo] for algo in ALGOS}


@pytest.fixture(scope="module")
def exported(runs: dict[str, Path]) -> dict[str, tuple]:
    return {algo: (export_actor(d), load_controller(d)) for algo, d in runs.items()}


@pytest.mark.parametrize("algo", ALGOS)
def test_onnxruntime_equals_torch(exported: dict, algo: str) -> None:
    res, model = exported[algo]
    assert res.onnx_path.name == DEFAULT_ONNX_FILE and res.onnx_path.exists()
    assert res.max_abs_diff is not None and res.max_abs_diff <= TOL
    actor = OnnxActor(res.onnx_path)
    obs = random_observations(model.observation_space, N, np.random.default_rng(1))
    assert np.abs(obs["observation"][:, 2:]).max() > 5  # velocities beyond the DDPG clip are exercised
    flat = flatten_observation(obs, actor.segments)

    got = actor.run_flat(flat)  # the batch through onnxruntime
    assert got.shape == (N, 6) and got.dtype == np.float32
    assert 0.0 <= got.min() and got.max() <= 1.0
    batch_ref, _ = model.predict(obs, deterministic=True)  # SB3 on the batch
    np.testing.assert_allclose(got, batch_ref, rtol=0, atol=TOL)
    with torch.no_grad():
        flat_ref = torch_actor(model)(torch.as_tensor(flat)).numpy()  # the module that was exported
    np.testing.assert_allclose(got, flat_ref, rtol=0, atol=TOL)

    singles = [{k: v[i] for k, v in obs.items()} for i in range(N)]
    one_ref = np.stack([model.predict(o, deterministic=True)[0] for o in singles])
    one_got = np.stack([actor(o) for o in singles])  # one observation per session.run
    assert one_got.shape == (N, 6)
    np.testing.assert_allclose(one_got, one_ref, rtol=0, atol=TOL)


def test_the_default_export_mirrors_the_run_outside_its_tree(exported: dict, runs: dict[str, Path]) -> None:
    """``export RUN_DIR`` writes outputs/exports/<the run's path under outputs/runs>/actor.onnx, not into the run."""
    for algo, run in runs.items():
        tree = run.parents[5]
        assert tree.name == "runs"
        res = exported[algo][0]
        assert res.onnx_path == tree.parent / "exports" / run.relative_to(tree) / DEFAULT_ONNX_FILE
        assert not list(run.glob("actor.*"))


def test_obs_clip_is_in_the_graph(exported: dict) -> None:
    obs = {"achieved_goal": np.float32([0.5, 0.6]), "desired_goal": np.float32([1.0, 1.2]),
           "observation": np.float32([0.5, 0.6, 5.0, -5.0])}
    fast = {**obs, "observation": np.float32([0.5, 0.6, 50.0, -50.0])}
    ddpg, ddpg_model = exported["ddpg"]
    assert ddpg.sidecar["preprocessing"]["obs_clip"] == 5.0
    actor = OnnxActor(ddpg.onnx_path)
    np.testing.assert_array_equal(actor(obs), actor(fast))  # clipped to +-5 before the MLP
    np.testing.assert_allclose(actor(fast), ddpg_model.predict(fast, deterministic=True)[0], atol=TOL)
    td3, td3_model = exported["td3"]
    assert td3.sidecar["preprocessing"]["obs_clip"] is None
    np.testing.assert_allclose(OnnxActor(td3.onnx_path)(fast), td3_model.predict(fast, deterministic=True)[0],
                               atol=TOL)


@pytest.mark.parametrize("algo", ALGOS)
def test_sidecar_matches_environment(exported: dict, runs: dict[str, Path], algo: str) -> None:
    res, model = exported[algo]
    side = json.loads(sidecar_path(res.onnx_path).read_text())
    assert res.sidecar_path == res.onnx_path.with_suffix(".json")
    env = ArmReachEnv(**env_kwargs(load_run_config(runs[algo])))
    space = env.observation_space

    segs = side["input"]["segments"]
    keys = ["achieved_goal", "desired_goal", "observation"]
    assert [s["key"] for s in segs] == sorted(space.spaces) == list(space.spaces) == keys
    assert [s["size"] for s in segs] == [space[s["key"]].shape[0] for s in segs] == [2, 2, 4]
    assert [s["offset"] for s in segs] == [0, 2, 4]
    assert side["input"]["shape"] == ["batch", 8] and side["input"]["name"] == INPUT_NAME
    assert [e["name"] for e in side["input"]["elements"]] == [
        "achieved_goal.q1", "achieved_goal.q2", "desired_goal.q1", "desired_goal.q2",
        "observation.q1", "observation.q2", "observation.dq1", "observation.dq2"]
    assert [e["unit"] for e in side["input"]["elements"]] == ["rad"] * 6 + ["rad/s"] * 2
    assert side["output"]["name"] == OUTPUT_NAME and side["output"]["muscles"] == list(MUSCLE_NAMES)
    assert side["output"]["shape"] == ["batch", 6] and side["output"]["range"] == [0.0, 1.0]
    assert side["control_period_s"] == env.params.dt == 0.02
    done = json.loads((runs[algo] / layout.DONE_FILE).read_text())
    assert side["run"]["config_hash"] == done["config_hash"] and side["run"]["algo"] == algo
    assert {"torch", "stable_baselines3", "onnx", "onnxruntime", "armrepro"} <= set(side["versions"])
    assert side["export_check"]["max_abs_diff"] <= TOL

    # the ONNX graph declares the same input / output
    sess = ort.InferenceSession(str(res.onnx_path), providers=["CPUExecutionProvider"])
    (inp,), (outp,) = sess.get_inputs(), sess.get_outputs()
    assert (inp.name, inp.shape[1], inp.type) == (INPUT_NAME, 8, "tensor(float)")
    assert (outp.name, outp.shape[1]) == (OUTPUT_NAME, 6)

    # the sidecar order is the order in which SB3's extractor concatenates a real env observation
    obs, _ = env.reset(seed=3)
    obs["observation"][2:] = [0.7, -0.4]
    flat = flatten_observation(obs, OnnxActor(res.onnx_path).segments)
    tensor, _ = model.policy.obs_to_tensor(obs)
    with torch.no_grad():
        features = model.actor.extract_features(tensor, model.actor.features_extractor).numpy()[0]
    np.testing.assert_array_equal(flat, features)


def test_metadata_copy_of_the_sidecar(exported: dict, tmp_path: Path) -> None:
    res, _ = exported["ddpg"]
    lone = tmp_path / "lone.onnx"
    shutil.copy(res.onnx_path, lone)  # without its .json
    embedded = load_sidecar(lone)
    assert embedded["input"] == res.sidecar["input"] and embedded["run"] == res.sidecar["run"]


@pytest.mark.slow
@pytest.mark.timeout(400)  # measured 27 s + 30 s for smoke_her_runs if first
def test_cli_out_and_errors(runs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "deploy" / "td3_actor.onnx"
    proc = subprocess.run([sys.executable, "-m", "armrepro.controllers.export", str(runs["td3"]), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and out.with_suffix(".json").exists() and "max |torch - onnxruntime|" in proc.stdout
    assert json.loads(out.with_suffix(".json").read_text())["onnx_file"] == out.name

    empty = tmp_path / "not_a_run"
    empty.mkdir()
    for argv, message in (([str(empty)], "model.zip not found"),
                          ([str(tmp_path / "missing")], "no such run directory"),
                          ([str(runs["td3"]), "--out", str(tmp_path / "a.txt")], ".onnx file")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 1
        assert message in capsys.readouterr().err
