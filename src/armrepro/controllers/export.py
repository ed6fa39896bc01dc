"""Export a trained controller's deterministic actor to ONNX, for a 50 Hz embedded controller.

    python -m armrepro.controllers.export RUN_DIR [--out deploy/actor.onnx] [--force]
    python -m armrepro.controllers.export --algo td3 --her true --strength 1 --seed 0 [--profile quick] [--backend batched]

The run is named by its directory or by its fields, spelled as training overrides
(:mod:`armrepro.controllers.named_run`). The default output is ``outputs/exports/<profile>/<backend>[/<variant>]/
algo=…/her=…/strength=…/seed=…/actor.onnx``: the run's path under ``outputs/runs`` mirrored, never
inside the run tree (which DVC tracks). An existing ONNX file or sidecar is replaced only with
``--force``, and nothing is written through a symlinked directory (``armrepro.controllers.output_guard``).

Only the actor is needed at run time (paper §IV.D). The ONNX graph contains everything between the
environment's observation and the muscle command, so a runtime only has to fill one float buffer:

* input ``obs``: float32 ``[batch, 8]``, SB3's ``CombinedExtractor`` order (sorted Dict keys:
  ``achieved_goal``, ``desired_goal``, ``observation``); the element table (index, name, unit,
  range) is the "Observation Space" of :class:`armrepro.task.env.ArmReachEnv`'s docstring.
* inside the graph: the optional clip of every input to [-obs_clip, obs_clip] (SB2 DDPG fidelity,
  ``algo.fidelity.obs_clip``), the actor MLP with its tanh squash (a squashed-Gaussian actor, SAC's:
  the deterministic action, tanh of its mean), the rescale from [-1, 1] to the action box [0, 1] and a
  clip to that box (float rounding can otherwise leave it by ~1e-7).
* output ``excitation``: float32 ``[batch, 6]`` in [0, 1], muscle order ``MUSCLE_NAMES``; hold each
  command for one control period (0.02 s).

Next to ``actor.onnx`` goes ``actor.json`` (:data:`SIDECAR_FORMAT`): input layout (names, offsets,
units), output muscle order, control period, obs clip, run coordinates, the config hash of the run's
``done.json``, library versions and the torch-vs-onnxruntime check done at export. The same JSON
(without that check) is stored in the ONNX file's metadata under ``armrepro.actor``. Uses torch's
TorchScript-based exporter (``dynamo=False``: no ``onnxscript`` needed), opset :data:`OPSET`; needs
``onnx`` (and ``onnxruntime`` for the check and :class:`OnnxActor`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armrepro.arm.params import N_MUSCLES
from armrepro.runs import layout
from armrepro.task.observation import OBS_LAYOUT

#: Format tag of the sidecar JSON.
SIDECAR_FORMAT = "armrepro.actor/1"
#: ONNX metadata key holding the sidecar JSON.
METADATA_KEY = "armrepro.actor"
OPSET = 17
INPUT_NAME = "obs"
OUTPUT_NAME = "excitation"
DEFAULT_ONNX_FILE = "actor.onnx"
#: Directory under the outputs root that mirrors ``outputs/runs`` with each run's exported actor.
EXPORTS_DIR = "exports"
#: Largest ONNX file an OnnxActor loads [bytes]: the paper's actor is about 20 KB.
ONNX_MAX_BYTES = 256 << 20
#: Excitations per output row (one per muscle).
N_MUSCLES_OUT = N_MUSCLES
#: Tolerance of the torch vs onnxruntime check at export (excitations, 0..1).
EXPORT_TOLERANCE = 1e-5

#: Names, units and meanings of the elements of the known observation keys, from their one definition
#: (``armrepro.task.observation.OBS_LAYOUT``, the Observation Space table of ArmReachEnv's docstring).
ELEMENTS: dict[str, tuple[tuple[str, str, str], ...]] = {
    key: tuple((e.name, e.unit, e.meaning) for e in entry.elements) for key, entry in OBS_LAYOUT.items()
}

__all__ = [
    "DEFAULT_ONNX_FILE", "ELEMENTS", "EXPORTS_DIR", "default_onnx_path", "EXPORT_TOLERANCE", "INPUT_NAME", "METADATA_KEY", "OPSET", "OUTPUT_NAME",
    "SIDECAR_FORMAT", "ExportResult", "OnnxActor", "Segment", "deterministic_action", "export_actor",
    "flatten_observation",
    "input_layout", "load_sidecar", "main", "random_observations", "sidecar_path", "torch_actor",
]


@dataclass(frozen=True)
class Segment:
    """One Dict entry of the flat input: ``obs[:, offset:offset + size]`` is ``obs_dict[key]``."""

    key: str
    offset: int
    size: int


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_actor` wrote, and its check (max |torch - onnxruntime| over ``n_checked`` rows)."""

    onnx_path: Path
    sidecar_path: Path
    sidecar: dict[str, Any]
    max_abs_diff: float | None
    n_checked: int


# --- layout --------------------------------------------------------------------------------
def input_layout(model: Any) -> list[Segment]:
    """Segments of the flat input, in the order the actor's ``CombinedExtractor`` concatenates them."""
    from stable_baselines3.common.torch_layers import CombinedExtractor

    fe = model.actor.features_extractor
    if not isinstance(fe, CombinedExtractor):
        raise TypeError(f"the actor's features extractor is {type(fe).__name__}, expected a "
                        "CombinedExtractor (a Dict-observation MultiInputPolicy)")
    segments, offset = [], 0
    for key in fe.extractors.keys():  # iteration order = concatenation order in CombinedExtractor.forward
        size = int(np.prod(model.observation_space[key].shape))
        segments.append(Segment(str(key), offset, size))
        offset += size
    return segments


def flatten_observation(obs: Mapping[str, Any], segments: list[Segment]) -> np.ndarray:
    """Dict observation (arrays (size,) or (B, size) per key) -> float32 (n_inputs,) or (B, n_inputs)."""
    parts = []
    for s in segments:
        part = np.asarray(obs[s.key], dtype=np.float32)
        if part.ndim not in (1, 2) or part.shape[-1] != s.size:
            raise ValueError(f"obs[{s.key!r}] must have shape ({s.size},) or (batch, {s.size}), "
                             f"got {part.shape}")
        parts.append(part)
    return np.concatenate(parts, axis=-1)


def random_observations(
    observation_space: Any, n: int, rng: np.random.Generator, speed: float = 20.0
) -> dict[str, np.ndarray]:
    """``n`` random Dict observations (float32): uniform in finite Box bounds, else in ±speed [rad/s]."""
    out = {}
    for key, box in observation_space.spaces.items():
        lo = np.where(np.isfinite(box.low), box.low, -speed).astype(np.float64)
        hi = np.where(np.isfinite(box.high), box.high, speed).astype(np.float64)
        out[key] = rng.uniform(lo, hi, (n, *box.shape)).astype(np.float32)
    return out


# --- torch side ----------------------------------------------------------------------------
def _obs_clip(model: Any) -> float | None:
    clip = getattr(model.actor.features_extractor, "clip", None)
    return None if clip is None else float(clip)


def deterministic_action(actor: Any, obs: Any) -> Any:
    """The action ``predict(deterministic=True)`` takes, before the rescale to the action box (torch tensors).

    A deterministic actor (DDPG, TD3): its output. A squashed-Gaussian actor (SAC: it has
    ``get_action_dist_params``): the mode of its distribution, tanh of the mean (no sample is drawn).
    """
    import torch as th

    if hasattr(actor, "get_action_dist_params"):
        mean, _log_std, _ = actor.get_action_dist_params(obs)
        return th.tanh(mean)
    return actor(obs)


def torch_actor(model: Any) -> Any:
    """``nn.Module``: flat float32 obs [batch, n_inputs] -> excitations [batch, 6] in [0, 1] (``predict``)."""
    import torch as th
    from torch import nn

    segments = input_layout(model)
    low = th.as_tensor(model.action_space.low, dtype=th.float32)
    high = th.as_tensor(model.action_space.high, dtype=th.float32)
    squash = bool(model.policy.squash_output)

    class FlatActor(nn.Module):
        """SB3 actor (features extractor incl. any clip, MLP, tanh) + rescale to the action box."""

        def __init__(self) -> None:
            super().__init__()
            self.actor = model.actor
            self.register_buffer("low", low)
            self.register_buffer("high", high)

        def forward(self, obs: th.Tensor) -> th.Tensor:
            parts = {s.key: obs[:, s.offset:s.offset + s.size] for s in segments}
            a = deterministic_action(self.actor, parts)
            if squash:  # BasePolicy.unscale_action: [-1, 1] -> [low, high]
                a = self.low + 0.5 * (a + 1.0) * (self.high - self.low)
            # unsquashed: BasePolicy.predict clips; squashed: only float rounding (~1e-7) leaves the box
            return th.clamp(a, self.low, self.high)

    return FlatActor().eval()


# --- sidecar -------------------------------------------------------------------------------
def sidecar_path(onnx_path: str | Path) -> Path:
    """Path of the JSON sidecar of an ONNX file: same name, ``.json``."""
    return Path(onnx_path).with_suffix(".json")


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import armrepro

    v = {"python": sys.version.split()[0], "armrepro": armrepro.__version__, "numpy": np.__version__,
         "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
         "gymnasium": gymnasium.__version__}
    for name in ("onnx", "onnxruntime"):
        try:
            v[name] = __import__(name).__version__
        except ImportError:
            pass
    return v


def _run_info(run_dir: Path, cfg: Any) -> dict[str, Any]:
    from armrepro.runs.identity import config_hash, run_key

    from armrepro.runs.done_record import read_done_or_empty

    done = read_done_or_empty(run_dir / layout.DONE_FILE)  # damaged or foreign: described as unfinished
    key = run_key(cfg)
    return {
        "run_dir": str(run_dir.resolve()),
        "relpath": key.relpath,
        "condition": key.condition,
        "algo": key.algo,
        "her": key.her,
        "strength": key.strength,
        "seed": key.seed,
        "finished": bool(done),
        # from done.json; a run without done.json (killed after model.zip) gets the hash of config.yaml
        "config_hash": done.get("config_hash", config_hash(cfg)),
        "steps": done.get("steps"),
        "fraction_success": done.get("fraction_success"),
        "trained_with": done.get("versions", {}),
    }


def _build_sidecar(model: Any, cfg: Any, run_dir: Path, onnx_name: str) -> dict[str, Any]:
    from armrepro.arm.params import MUSCLE_CODES, MUSCLE_NAMES, ArmParams

    segments = input_layout(model)
    n_in = segments[-1].offset + segments[-1].size
    elements = []
    for s in segments:
        known = ELEMENTS.get(s.key)
        for i in range(s.size):
            name, unit, desc = known[i] if known and len(known) == s.size else (str(i), "", s.key)
            elements.append({"index": s.offset + i, "name": f"{s.key}.{name}", "unit": unit,
                             "description": desc})
    clip = _obs_clip(model)
    return {
        "format": SIDECAR_FORMAT,
        "onnx_file": onnx_name,
        "opset": OPSET,
        "input": {
            "name": INPUT_NAME, "dtype": "float32", "shape": ["batch", n_in],
            "segments": [{"key": s.key, "offset": s.offset, "size": s.size,
                          "elements": [e["name"].split(".", 1)[1]
                                       for e in elements[s.offset:s.offset + s.size]]}
                         for s in segments],
            "elements": elements,
            "order_rule": "sorted Dict keys, as SB3's CombinedExtractor concatenates them",
        },
        "output": {
            "name": OUTPUT_NAME, "dtype": "float32", "shape": ["batch", len(MUSCLE_NAMES)],
            "unit": "muscle excitation, 0..1", "range": [float(model.action_space.low.min()),
                                                          float(model.action_space.high.max())],
            "muscles": list(MUSCLE_NAMES), "muscle_codes": list(MUSCLE_CODES),
        },
        "preprocessing": {
            "obs_clip": clip,
            "steps": ([f"clip every input to [-{clip}, {clip}]"] if clip is not None else [])
            + ["actor MLP (" + "-".join(str(w) for w in cfg.algo.net_arch) + ", ReLU)",
               "tanh" if model.policy.squash_output else "clip to the action box",
               "rescale [-1, 1] -> [low, high]: low + (a + 1) / 2 * (high - low)",
               "clip to [low, high] (removes float rounding, <= 1e-7)"],
            "action_low": model.action_space.low.tolist(),
            "action_high": model.action_space.high.tolist(),
        },
        "control_period_s": float(ArmParams(strength=float(cfg.strength)).dt),
        "deterministic": True,
        "run": _run_info(run_dir, cfg),
        "versions": _versions(),
    }


def _checked_sidecar(text: str, source: str) -> dict[str, Any]:
    """The sidecar JSON ``text`` read from ``source``; ValueError naming ``source`` unless it is one of ours."""
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{source}: not an exported actor's sidecar (not JSON: {err})") from None
    segments = data.get("input", {}).get("segments") if isinstance(data, dict) and isinstance(data.get("input"), dict) \
        else None
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT or not isinstance(segments, list) or not all(
            isinstance(s, dict) and isinstance(s.get("key"), str) and all(
                isinstance(s.get(k), int) and not isinstance(s.get(k), bool) and s[k] >= 0 for k in ("offset", "size"))
            for s in segments):
        raise ValueError(f"{source}: not an exported actor's sidecar (expected format {SIDECAR_FORMAT!r} with "
                         f"input.segments of key, offset and size; python -m armrepro.controllers.export writes it)")
    return data


def load_sidecar(onnx_path: str | Path) -> dict[str, Any]:
    """The sidecar of an exported actor: ``<name>.json`` next to it, else the ONNX metadata copy.

    ValueError naming the file for a sidecar that is not JSON or not of :data:`SIDECAR_FORMAT`.
    """
    path = sidecar_path(onnx_path)
    if path.exists():
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as err:
            raise ValueError(f"{path}: not an exported actor's sidecar (not UTF-8 text: {err})") from None
        return _checked_sidecar(text, str(path))
    import onnx

    props = {p.key: p.value for p in onnx.load(str(onnx_path), load_external_data=False).metadata_props}
    if METADATA_KEY not in props:
        raise FileNotFoundError(f"{path} not found and {onnx_path} has no {METADATA_KEY!r} metadata")
    return _checked_sidecar(props[METADATA_KEY], f"{onnx_path} (metadata {METADATA_KEY!r})")


# --- onnxruntime side ----------------------------------------------------------------------
class OnnxActor:
    """An exported actor under onnxruntime: ``actor(obs_dict)`` -> (6,) excitations, like ``predict``."""

    def __init__(self, onnx_path: str | Path, threads: int = 1) -> None:
        import onnxruntime as ort

        from armrepro.validation.files import check_received

        self.path = Path(onnx_path)
        check_received(self.path, ONNX_MAX_BYTES, "an exported actor")  # ValueError: a device, or too large
        self.sidecar = load_sidecar(self.path)
        self.segments = [Segment(s["key"], s["offset"], s["size"]) for s in self.sidecar["input"]["segments"]]
        self.n_inputs = sum(s.size for s in self.segments)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        try:
            self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # noqa: BLE001 - onnxruntime's InvalidProtobuf, InvalidGraph, Fail, ...
            first = (str(err).strip().splitlines() or [""])[0][:200]
            raise ValueError(f"{self.path}: not a loadable ONNX model ({type(err).__name__}: {first})") from None
        self._check_signature()

    def _check_signature(self) -> None:
        """ValueError naming the file unless the graph maps float32 [batch, n_inputs] to float32 [batch, 6]
        in [0, 1]."""
        ins, outs = self.session.get_inputs(), self.session.get_outputs()
        if [i.name for i in ins] != [INPUT_NAME] or ins[0].type != "tensor(float)" or not outs:
            raise ValueError(f"{self.path}: not an exported actor: expects inputs "
                             f"{[(i.name, i.type) for i in ins]}, not one float32 {INPUT_NAME!r}")
        probe = self.run_flat(np.zeros((2, self.n_inputs), dtype=np.float32))
        if not np.all((probe >= 0) & (probe <= 1)):
            raise ValueError(f"{self.path}: not an exported actor: its excitations leave [0, 1] on a zero input")

    def run_flat(self, obs: np.ndarray) -> np.ndarray:
        """Flat float32 observations [batch, n_inputs] -> excitations [batch, 6]; ValueError naming the file
        for an output of another shape or dtype."""
        obs = np.asarray(obs, dtype=np.float32)
        try:
            out = self.session.run(None, {INPUT_NAME: obs})[0]
        except Exception as err:  # noqa: BLE001 - a graph that does not take this input
            first = (str(err).strip().splitlines() or [""])[0][:200]
            raise ValueError(f"{self.path}: the actor cannot run on float32 {list(obs.shape)} "
                             f"({type(err).__name__}: {first})") from None
        want = (obs.shape[0], N_MUSCLES_OUT)
        if not isinstance(out, np.ndarray) or out.dtype != np.float32 or out.shape != want:
            shape, dtype = getattr(out, "shape", None), getattr(out, "dtype", type(out).__name__)
            raise ValueError(f"{self.path}: not an exported actor: its output is {dtype} {shape}, expected "
                             f"float32 {want} (batch, muscles)")
        return out

    def __call__(self, obs: Mapping[str, Any]) -> np.ndarray:
        """One Dict observation (or a batch: arrays (B, size)) -> excitations (6,) (or (B, 6))."""
        flat = flatten_observation(obs, self.segments)
        return self.run_flat(flat.reshape(1, -1))[0] if flat.ndim == 1 else self.run_flat(flat)


# --- export --------------------------------------------------------------------------------
def _write_onnx(module: Any, n_inputs: int, path: Path, sidecar: dict[str, Any]) -> None:
    import onnx
    import torch as th

    tmp = path.with_name(path.name + ".tmp")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # the TorchScript exporter is deprecated
        warnings.filterwarnings("ignore", category=UserWarning, module=r"torch\.onnx")
        with th.no_grad():
            th.onnx.export(module, (th.zeros(1, n_inputs),), str(tmp), dynamo=False, opset_version=OPSET,
                           input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
                           dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
                           do_constant_folding=True)
    proto = onnx.load(str(tmp))
    names = ", ".join(f"{e['index']} {e['name']} [{e['unit']}]" for e in sidecar["input"]["elements"])
    proto.graph.input[0].doc_string = f"float32 [batch, {n_inputs}]: {names}"
    proto.graph.output[0].doc_string = ("float32 [batch, 6] excitations 0..1: "
                                        + ", ".join(sidecar["output"]["muscles"]))
    proto.doc_string = (f"armrepro deterministic actor of {sidecar['run']['relpath']} "
                        f"(config {sidecar['run']['config_hash']}); control period "
                        f"{sidecar['control_period_s']} s")
    del proto.metadata_props[:]
    entry = proto.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(sidecar, sort_keys=True)
    onnx.checker.check_model(proto, full_check=True)
    onnx.save(proto, str(tmp))
    os.replace(tmp, path)


def _check(module: Any, model: Any, onnx_path: Path, n: int, seed: int) -> float | None:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return None
    import torch as th

    import onnxruntime as ort

    obs = random_observations(model.observation_space, n, np.random.default_rng(seed))
    flat = flatten_observation(obs, input_layout(model))
    with th.no_grad():
        ref = module(th.as_tensor(flat)).numpy()
    # the file just written, without a sidecar: an existing <name>.json is not ours to read
    opts = ort.SessionOptions()
    opts.intra_op_num_threads, opts.inter_op_num_threads = 1, 1
    session = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
    got = session.run(None, {INPUT_NAME: flat.astype(np.float32)})[0]
    return float(np.max(np.abs(got - ref)))


def default_onnx_path(run_dir: str | Path) -> Path:
    """Where a run's actor goes by default: ``actor.onnx`` in its path under ``outputs/runs`` mirrored under
    ``outputs/exports`` (ValueError for a run outside an ``outputs/runs`` tree)."""
    return layout.derived_dir(run_dir, EXPORTS_DIR) / DEFAULT_ONNX_FILE


def export_actor(run_dir: str | Path, out: str | Path | None = None, check: int = 256,
                 force: bool = False) -> ExportResult:
    """Export the run's actor to ``out`` (default :func:`default_onnx_path`) + sidecar; check ``check`` rows.

    ``armrepro.controllers.output_guard.OutputRefused`` (before any work) when the ONNX file or its sidecar exists
    (unless ``force``) or would be written through a symlink (never).
    """
    from armrepro.controllers.output_guard import check_outputs
    from armrepro.runs import load_controller, load_run_config

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no such run directory")
    if not (run_dir / layout.MODEL_FILE).exists():
        raise FileNotFoundError(f"{run_dir / layout.MODEL_FILE} not found: {run_dir} holds no trained "
                                "controller (not a run directory, or its training has not finished)")
    onnx_path = Path(out) if out is not None else default_onnx_path(run_dir)
    if onnx_path.suffix != ".onnx":
        raise ValueError(f"--out must name a .onnx file, got {onnx_path}")
    # a default path: no symlink from <outputs>/exports down; a path the user named: its own directory
    root = layout.runs_tree_of(run_dir).parent / EXPORTS_DIR if out is None else None  # type: ignore[union-attr]
    check_outputs([onnx_path, sidecar_path(onnx_path)], force, root, "exported actor")
    cfg = load_run_config(run_dir)
    model = load_controller(run_dir)
    onnx_path.parent.mkdir(parents=True, exist_ok=True)
    module = torch_actor(model)
    segments = input_layout(model)
    sidecar = _build_sidecar(model, cfg, run_dir, onnx_path.name)
    n_in = segments[-1].offset + segments[-1].size
    _write_onnx(module, n_in, onnx_path, sidecar)
    diff = _check(module, model, onnx_path, check, seed=0) if check > 0 else None
    if diff is not None and not diff <= EXPORT_TOLERANCE:
        raise RuntimeError(f"{onnx_path}: onnxruntime differs from torch by {diff:.3g} "
                           f"(> {EXPORT_TOLERANCE})")
    sidecar["export_check"] = {"rows": int(check) if diff is not None else 0, "max_abs_diff": diff,
                               "tolerance": EXPORT_TOLERANCE,
                               "note": "random inputs; max |torch - onnxruntime| of the excitations"}
    side = sidecar_path(onnx_path)
    tmp = side.with_name(side.name + ".tmp")
    tmp.write_text(json.dumps(sidecar, indent=2) + "\n")
    os.replace(tmp, side)
    return ExportResult(onnx_path, side, sidecar, diff, int(check) if diff is not None else 0)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    from armrepro.controllers.named_run import run_from_args, run_parser

    ap = run_parser("python -m armrepro.controllers.export", __doc__.split("\n\n")[0], argv)
    ap.add_argument("--out", type=Path, default=None,
                    help=f"ONNX file to write (default: outputs/exports/<the run's path under outputs/runs>/"
                         f"{DEFAULT_ONNX_FILE}); the sidecar gets .json")
    ap.add_argument("--force", action="store_true",
                    help="replace an existing ONNX file and its sidecar (never written through a symlink)")
    args = ap.parse_args(argv)
    from armrepro.controllers.output_guard import OutputRefused

    try:
        res = export_actor(run_from_args(args), args.out, force=args.force)
    except OutputRefused as err:  # the outputs are in the way: refused, exit status 1
        ap.exit(1, f"{ap.prog}: error: {err}\n")
    except (OSError, ValueError, TypeError) as err:  # a bad input or run: one line, exit status 1
        from armrepro.cli.overrides import fail

        fail(ap.prog, err)
    s = res.sidecar
    print(f"wrote {res.onnx_path} ({res.onnx_path.stat().st_size / 1024:.1f} KiB) and {res.sidecar_path}")
    print(f"  run {s['run']['relpath']}, config {s['run']['config_hash']}, "
          f"obs clip {s['preprocessing']['obs_clip']}")
    print(f"  input  {INPUT_NAME}: float32 {s['input']['shape']} = "
          + ", ".join(e["name"] for e in s["input"]["elements"]))
    print(f"  output {OUTPUT_NAME}: float32 {s['output']['shape']} in [0, 1] = "
          + ", ".join(s["output"]["muscles"]))
    if res.max_abs_diff is not None:
        print(f"  check: max |torch - onnxruntime| = {res.max_abs_diff:.2e} on {res.n_checked} random inputs")
    else:
        print("  check skipped (onnxruntime not installed)")
    if s["run"]["fraction_success"] == 0:
        print("  note: this controller reached no target in its final evaluation", file=sys.stderr)

if __name__ == "__main__":
    main()
