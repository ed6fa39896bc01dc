"""Controllers and checkpoints load without running code: weights only, no pickles (hardening issue, item 6).

A shared ``model.zip`` is planted with payloads that write a marker file when unpickled: in the
``data`` entry SB3's own ``load`` cloudpickles, and as a pickled object in ``policy.pth``. Each
payload is first shown to run under the unsafe loader (so the test can fail), then not to run
under ``load_controller``, ``python -m armrepro.controllers.export``, ``python -m armrepro.controllers.replay`` and the
``evaluate`` stage. Checkpoints of both backends are plain data and resume bit-identically.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
import pickle
import random
import re
import shutil
import zipfile
from collections import OrderedDict, deque
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch as th
from helpers import (REPO, crash_after_checkpoint, curve_without_timing, policy_files, smoke,
                     write_study_plan)

from armrepro.batched.trainer import CHECKPOINT_FILE, BatchedTrainer
from armrepro.controllers.export import export_actor, random_observations
from armrepro.controllers.export import main as export_main
from armrepro.controllers.replay import main as replay_main
from armrepro.storage.plainstate import StateFileError, load_npz, load_torch, save_npz, save_torch
from armrepro.rl import checkpoint
from armrepro.rl.algos import SB2TD3
from armrepro.rl.build import make_vec_env
from armrepro.runs import driver, layout, load_controller, load_run_config
from armrepro.runs.artifacts import CHECKPOINT_COMPLETE, checkpoint_dir
from armrepro.runs.backends import Sb3Backend
from armrepro.runs.controller import ControllerLoadError
from armrepro.runs.identity import run_dir_of
from armrepro.stages import evaluate

RELPATH = "algo=td3/her=True/strength=1.0/seed=0"  # the td3 run of conftest's smoke_her_runs


class Payload:
    """Unpickling this runs ``exec``: it writes ``marker`` (what a stranger's file could do)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return exec, (f"open({self.marker!r}, 'w').write('payload ran')",)


def _rewrite_zip(path: Path, **entries: bytes) -> None:
    with zipfile.ZipFile(path) as z:
        content = {n: z.read(n) for n in z.namelist()}
    content.update(entries)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for n, b in content.items():
            z.writestr(n, b)


def plant_data_payload(model_zip: Path, marker: Path) -> None:
    """SB3's ``data`` entry: its cloudpickled ``policy_class`` becomes the payload."""
    with zipfile.ZipFile(model_zip) as z:
        data = json.loads(z.read("data"))
    data["policy_class"][":serialized:"] = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    _rewrite_zip(model_zip, data=json.dumps(data).encode())


def plant_weights_payload(model_zip: Path, marker: Path) -> None:
    """``policy.pth`` becomes a torch file holding the payload object (and the data payload too)."""
    plant_data_payload(model_zip, marker)
    buf = io.BytesIO()
    th.save({"actor.mu.0.weight": Payload(marker)}, buf)
    _rewrite_zip(model_zip, **{"policy.pth": buf.getvalue()})


def _copy_run(src: Path, outputs: Path) -> Path:
    """A copy of a finished smoke run where the stages look for it (``outputs/runs/smoke/sb3/...``)."""
    dst = outputs / "runs" / "smoke" / "sb3" / RELPATH
    shutil.copytree(src, dst)
    return dst


@pytest.fixture(scope="module")
def planted(smoke_her_runs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Copies of the td3 smoke run: ``data`` payload only, and ``policy.pth`` payload; one marker each."""
    root = tmp_path_factory.mktemp("planted")
    out: dict[str, Any] = {}
    for kind, plant in (("data", plant_data_payload), ("weights", plant_weights_payload)):
        run = _copy_run(smoke_her_runs["td3"], root / kind)
        marker = root / f"{kind}.marker"
        plant(run / layout.MODEL_FILE, marker)
        out[kind] = (run, marker)
        out[f"{kind}_outputs"] = root / kind
        write_study_plan(root / kind, "smoke", "sb3")
    return out


# --- the payloads are real ----------------------------------------------------------------------
def test_planted_payloads_run_under_the_unsafe_loaders(planted: dict[str, Any]) -> None:
    run, marker = planted["data"]
    cfg = load_run_config(run)
    with contextlib.suppress(Exception):  # the payload replaced policy_class; what matters is that it ran
        SB2TD3.load(run / layout.MODEL_FILE, env=make_vec_env(cfg))  # SB3's own load: cloudpickle
    assert marker.read_text() == "payload ran"
    marker.unlink()
    run, marker = planted["weights"]
    with zipfile.ZipFile(run / layout.MODEL_FILE) as z:
        th.load(io.BytesIO(z.read("policy.pth")), weights_only=False)
    assert marker.read_text() == "payload ran"
    marker.unlink()


# --- load_controller ---------------------------------------------------------------------------
def _observations(model: Any, n: int = 64) -> dict[str, np.ndarray]:
    return random_observations(model.observation_space, n, np.random.default_rng(3))


@pytest.mark.parametrize("algo", ["ddpg", "td3"])
def test_load_controller_predicts_bit_identically_to_sb3_load(smoke_her_runs: dict[str, Path], algo: str) -> None:
    run = smoke_her_runs[algo]
    cfg = load_run_config(run)
    rng_before = (np.random.get_state()[1].copy(), random.getstate(), th.get_rng_state().clone())
    threads = th.get_num_threads()
    ours = load_controller(run)
    assert np.array_equal(np.random.get_state()[1], rng_before[0]) and random.getstate() == rng_before[1]
    assert th.equal(th.get_rng_state(), rng_before[2]) and th.get_num_threads() == threads
    theirs = type(ours).load(run / layout.MODEL_FILE, env=make_vec_env(cfg))  # our own file: trusted here
    assert type(ours) is type(theirs)
    for (n, a), (m, b) in zip(ours.policy.state_dict().items(), theirs.policy.state_dict().items(), strict=True):
        assert n == m and th.equal(a, b), n
    assert (ours.num_timesteps, ours._n_updates) == (theirs.num_timesteps, theirs._n_updates)
    obs = _observations(ours)
    np.testing.assert_array_equal(ours.predict(obs, deterministic=True)[0], theirs.predict(obs, deterministic=True)[0])


def test_load_controller_ignores_the_data_payload(planted: dict[str, Any], smoke_her_runs: dict[str, Path]) -> None:
    run, marker = planted["data"]
    model = load_controller(run)
    assert not marker.exists()
    clean = load_controller(smoke_her_runs["td3"])
    obs = _observations(model)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], clean.predict(obs, deterministic=True)[0])


def test_load_controller_refuses_a_pickled_policy_naming_the_file(planted: dict[str, Any]) -> None:
    run, marker = planted["weights"]
    with pytest.raises(ControllerLoadError, match=re.escape(str(run / layout.MODEL_FILE)) + ".*policy.pth"):
        load_controller(run)
    assert not marker.exists()


def test_load_controller_names_the_file_of_truncated_or_foreign_weights(smoke_her_runs: dict[str, Path],
                                                                        tmp_path: Path) -> None:
    run = _copy_run(smoke_her_runs["td3"], tmp_path / "cut")
    zpath = run / layout.MODEL_FILE
    zpath.write_bytes(zpath.read_bytes()[: zpath.stat().st_size // 2])
    with pytest.raises(ControllerLoadError, match=re.escape(str(zpath)) + ": unreadable model.zip"):
        load_controller(run)
    other = _copy_run(smoke_her_runs["td3"], tmp_path / "foreign")
    shutil.copy(smoke_her_runs["ddpg"] / layout.MODEL_FILE, other / layout.MODEL_FILE)  # DDPG weights, TD3 config
    with pytest.raises(ControllerLoadError, match="do not fit the config"):
        load_controller(other)


# --- export, replay, the evaluate stage ------------------------------------------------------------
def test_export_runs_no_payload(planted: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run, marker = planted["data"]
    res = export_actor(run, tmp_path / "actor.onnx", check=16)
    assert res.onnx_path.is_file() and res.max_abs_diff is not None and res.max_abs_diff <= 1e-5
    assert not marker.exists()
    run, marker = planted["weights"]
    with pytest.raises(SystemExit) as exc:
        export_main([str(run), "--out", str(tmp_path / "bad.onnx")])
    assert exc.value.code == 1
    assert f"{run / layout.MODEL_FILE}: policy.pth is not a plain weights file" in capsys.readouterr().err
    assert not marker.exists() and not (tmp_path / "bad.onnx").exists()


def test_replay_runs_no_payload(planted: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run, marker = planted["data"]
    replay_main([str(run), "--reaches", "1", "--no-gif", "--out", str(tmp_path / "ok")])
    assert (tmp_path / "ok" / "replay.mcap").is_file() and not marker.exists()
    run, marker = planted["weights"]
    with pytest.raises(SystemExit) as exc:
        replay_main([str(run), "--reaches", "1", "--no-gif", "--out", str(tmp_path / "bad")])
    assert exc.value.code == 1
    assert f"{run / layout.MODEL_FILE}: policy.pth is not a plain weights file" in capsys.readouterr().err
    assert not marker.exists()


def _evaluate(outputs: Path) -> None:
    evaluate.main(["--params", str(REPO / "params.yaml"), "--profile", "smoke", "--backend", "sb3",
                   "--outputs", str(outputs), "--allow-partial", "--jobs", "1", "--n-reaches", "2",
                   "--radius", "0.075"])


def test_evaluate_stage_runs_no_payload(planted: dict[str, Any]) -> None:
    run, marker = planted["data"]
    outputs = planted["data_outputs"]
    _evaluate(outputs)
    assert (outputs / "smoke" / "sb3" / "eval" / "runs.csv").is_file() and not marker.exists()
    run, marker = planted["weights"]
    with pytest.raises((ControllerLoadError, SystemExit)) as exc:  # the stage may turn it into an exit
        _evaluate(planted["weights_outputs"])
    assert str(run / layout.MODEL_FILE) in str(exc.value) or RELPATH in str(exc.value)
    assert not marker.exists()


# --- plain-state files -------------------------------------------------------------------------------
def _same(a: Any, b: Any, where: str = "state") -> None:
    """Equal values *and* types, recursively (NaN equal to NaN)."""
    assert type(a) is type(b), f"{where}: {type(a)} != {type(b)}"
    if isinstance(a, th.Tensor):
        assert a.dtype == b.dtype and a.shape == b.shape and th.equal(a, b), where
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert a.shape == b.shape, where
        for i, (x, y) in enumerate(zip(a.ravel(), b.ravel())):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, (np.ndarray, np.generic)):
        assert a.dtype == b.dtype and np.shape(a) == np.shape(b), where
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), where
    elif isinstance(a, dict):
        assert list(a) == list(b), where
        for k in a:
            _same(k, next(x for x in b if x == k), f"{where} key")
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple, deque)):
        assert len(a) == len(b), where
        if isinstance(a, deque):
            assert a.maxlen == b.maxlen, where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert a == b, where
        if isinstance(a, float):
            assert str(a) == str(b), where  # -0.0 stays -0.0


def _every_kind() -> dict[Any, Any]:
    rng = np.random.default_rng(0)
    pcg = np.random.Generator(np.random.PCG64(7)).bit_generator.state  # 128-bit ints
    return {
        "pcg": pcg, "numpy_legacy": np.random.RandomState(1).get_state(), "python": random.Random(2).getstate(),
        "torch_rng": th.Generator().manual_seed(3).get_state(), 0: None, (1, "a"): -0.0,
        "floats": [float("nan"), float("inf"), -float("inf"), 1e-310, 0.1], "big": 2 ** 130 + 1,
        "scalars": (np.float32(0.1), np.float64(-2.5), np.bool_(True), np.int64(-3), np.uint32(4)),
        "arrays": OrderedDict(small=np.array([[1.5, np.nan]], dtype=np.float32), big=rng.normal(size=(40, 3)),
                              flags=rng.random(50) < 0.5, idx=np.arange(30, dtype=np.int64),
                              empty=np.zeros((0, 6), np.float32), cplx=np.array([1 + 2j, 3j]),
                              key=np.arange(624, dtype=np.uint32)),
        "infos": np.array([[{"is_success": np.bool_(False), "terminal_observation": {"q": np.ones(2, np.float32)}}],
                           [{}]], dtype=object),
        "tensors": {"w": th.randn(5, 4, generator=th.Generator().manual_seed(0)), "step": th.tensor(3.0),
                    "half": th.ones(3, dtype=th.float16), "view": th.arange(12.0).reshape(3, 4)[1]},
        "buffer": deque([{"r": -1.25, "l": 50}], maxlen=100), "text": "ü", "nested": [[], (), {}],
    }


@pytest.mark.parametrize("save, load, name", [(save_npz, load_npz, "s.npz"), (save_torch, load_torch, "s.pt")])
def test_plain_state_round_trip_keeps_values_and_types(tmp_path: Path, save: Any, load: Any, name: str) -> None:
    tree = _every_kind()
    save(tmp_path / name, tree)
    _same(tree, load(tmp_path / name))
    _assert_plain(tmp_path / name)


@pytest.mark.parametrize("bad", [lambda: None, {"obj": object()}, [th.nn.Linear(1, 1)], np.array(["s"]),
                                 {"gen": np.random.default_rng(0)}])
def test_plain_state_refuses_objects_naming_where(tmp_path: Path, bad: Any) -> None:
    with pytest.raises(TypeError, match=r"^state"):
        save_npz(tmp_path / "x.npz", {"a": bad})
    assert not (tmp_path / "x.npz").exists()


def test_plain_state_readers_refuse_pickles(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    th.save({"format": "armrepro.plainstate/1", "tree": Payload(marker)}, tmp_path / "evil.pt")
    with pytest.raises(StateFileError, match=re.escape(str(tmp_path / "evil.pt"))):
        load_torch(tmp_path / "evil.pt")
    with open(tmp_path / "evil.npz", "wb") as f:
        np.savez(f, __tree__=np.array([Payload(marker)], dtype=object))
    with pytest.raises(StateFileError, match=re.escape(str(tmp_path / "evil.npz"))):
        load_npz(tmp_path / "evil.npz")
    assert not marker.exists()
    np.load(tmp_path / "evil.npz", allow_pickle=True)["__tree__"]  # the file is a real payload
    assert marker.exists()


def _assert_plain(path: Path) -> None:
    """``path`` opens with the pickle-free readers only; a .npz has no object arrays in it."""
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            for n in z.files:
                assert z[n].dtype != object
    elif path.suffix == ".pt":
        th.load(path, weights_only=True)
    else:
        assert path.name in (driver.STATE_FILE, CHECKPOINT_COMPLETE), path
        if path.name == driver.STATE_FILE:
            json.loads(path.read_text())


# --- training checkpoints ----------------------------------------------------------------------
def test_sb3_checkpoint_is_plain_and_resumes_bit_identically(tmp_path: Path,
                                                             smoke_her_runs: dict[str, Path]) -> None:
    assert Sb3Backend.checkpoint_files == checkpoint.FILES
    cfg = smoke(f"out_root={tmp_path}", "algo=td3", "her=true")
    run = run_dir_of(cfg)
    crash_after_checkpoint(cfg, 200)  # mid-run: past learning_starts, HER episodes in the buffer
    ckpt = checkpoint_dir(run, 200)
    names = {p.name for p in ckpt.iterdir()}
    assert names == {*checkpoint.FILES, driver.STATE_FILE, CHECKPOINT_COMPLETE}
    for p in ckpt.iterdir():
        _assert_plain(p)
    # a resumed run equals the uninterrupted one (conftest's td3 run: the same config, another root)
    driver.train_run(cfg)
    assert "resumed from step 200" in (run / layout.TRAIN_LOG_FILE).read_text()
    ref = smoke_her_runs["td3"]
    pd.testing.assert_frame_equal(curve_without_timing(run), curve_without_timing(ref))
    assert policy_files(run) == policy_files(ref)


def test_sb3_run_with_action_noise_resumes_bit_identically(tmp_path: Path) -> None:
    """The reading action-noise (SB3 NormalActionNoise draws from np.random, whose state is checkpointed)."""
    whole = smoke(f"out_root={tmp_path / 'whole'}", "algo=ddpg", "her=true", "reading=action-noise")
    driver.train_run(whole)
    cfg = smoke(f"out_root={tmp_path / 'cut'}", "algo=ddpg", "her=true", "reading=action-noise")
    crash_after_checkpoint(cfg, 200)
    driver.train_run(cfg)
    assert "resumed from step 200" in (run_dir_of(cfg) / layout.TRAIN_LOG_FILE).read_text()
    pd.testing.assert_frame_equal(curve_without_timing(run_dir_of(cfg)), curve_without_timing(run_dir_of(whole)))
    assert policy_files(run_dir_of(cfg)) == policy_files(run_dir_of(whole))


def test_sb3_checkpoint_with_a_planted_pickle_is_refused(tmp_path: Path) -> None:
    cfg = smoke("algo=ddpg", "her=false")
    b = Sb3Backend([cfg])
    b.learn(120)
    b.save_state(0, tmp_path)
    marker = tmp_path / "marker"
    th.save({"format": "armrepro.plainstate/1", "tree": "{}", "arrays": "{}", "blobs": [Payload(marker)]},
            tmp_path / checkpoint.POLICY_FILE)
    with pytest.raises(StateFileError, match=re.escape(str(tmp_path / checkpoint.POLICY_FILE))):
        Sb3Backend([cfg]).load_states([tmp_path])
    assert not marker.exists()


def test_batched_checkpoint_is_plain_and_restores_every_seed_exactly(tmp_path: Path) -> None:
    cfg = smoke("algo=td3", "her=true", "backend=batched")
    cfgs = [replace(cfg, seed=s) for s in (0, 1)]
    a = BatchedTrainer(cfgs)
    a.learn(250)  # past learning_starts: Adam moments, TD3 target noise, HER episodes in the buffer
    dirs = [tmp_path / f"seed{k}" for k in range(2)]
    for k, d in enumerate(dirs):
        d.mkdir()
        a.save_state(k, d)
        assert [p.name for p in d.iterdir()] == [CHECKPOINT_FILE]
        _assert_plain(d / CHECKPOINT_FILE)
    b = BatchedTrainer(cfgs)
    b.load_states(dirs)
    for k in range(2):
        _same(a.seed_state(k), b.seed_state(k))
    a.learn(300)
    b.learn(300)
    for (n, x), y in zip(a.policy.state_dict().items(), b.policy.state_dict().values()):
        assert th.equal(x, y), n


# --- no unsafe loader left in the package -----------------------------------------------------------
UNSAFE = [
    (r"^\s*(import|from)\s+(c?pickle|cloudpickle|dill|joblib|shelve|marshal)\b", "a pickle module"),
    (r"weights_only\s*=\s*False", "torch.load(weights_only=False)"),
    (r"allow_pickle\s*=\s*True", "np.load(allow_pickle=True)"),
    (r"\b(ALGOS\[[^\]]*\]|sb3_class\([^)]*\)|SB2TD3|SB2DDPG|TD3|DDPG|BaseAlgorithm|cls)\.load\(", "SB3's load"),
    (r"\.load_replay_buffer\(|load_from_zip_file\(|\.set_parameters\(", "SB3's zip / buffer loaders"),
    (r"yaml\.(unsafe_load|full_load|load)\(|read_pickle\(", "an unsafe YAML / pandas loader"),
]


def test_no_unsafe_loader_in_the_package() -> None:
    found = []
    for path in sorted((REPO / "src" / "armrepro").rglob("*.py")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            for pattern, what in UNSAFE:
                if re.search(pattern, line):
                    found.append(f"{path.relative_to(REPO)}:{i}: {what}: {line.strip()}")
            if re.search(r"\b(th|torch)\.load\(", line) and "weights_only=True" not in line:
                found.append(f"{path.relative_to(REPO)}:{i}: torch.load without weights_only=True")
    assert found == []
