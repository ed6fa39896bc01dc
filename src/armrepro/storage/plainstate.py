"""Checkpoint state as plain data, written and read without pickle.

A *state tree* is nested ``dict`` / ``OrderedDict`` / ``list`` / ``tuple`` / ``deque`` whose leaves
are ``None``, ``bool``, ``int`` (any size: PCG64 states have 128-bit ints), ``float`` (NaN and
infinities included), ``str``, numpy scalars, numpy arrays (numeric or bool; object arrays element
by element) and torch tensors. Its structure goes to JSON (every container tagged, so dict keys
keep their type and tuples stay tuples); arrays and tensors go to binary blobs. Two containers:

* :func:`save_npz` / :func:`load_npz`: one ``.npz`` (the JSON as a uint8 array ``__tree__``), read
  with ``np.load(allow_pickle=False)``;
* :func:`save_torch` / :func:`load_torch`: one ``torch.save`` file of ``{format, tree, blobs}``
  (tensors, numpy arrays as raw-byte uint8 tensors), read with ``torch.load(weights_only=True)``.

Values come back bit for bit, with their types (numpy dtype, torch dtype, numpy scalar type,
tuple vs list, OrderedDict vs dict, deque maxlen). Nothing else can be stored: an unsupported
object raises :class:`TypeError` naming where it is in the tree, so no state is silently lost.
A file that cannot be read raises :class:`StateFileError` naming the file.
"""

from __future__ import annotations

import json
import os
import sys
import zipfile
from collections import OrderedDict, deque
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

FORMAT = "armrepro.plainstate/1"  # a tag written into every state file: it keeps the module's first name
TREE_KEY = "__tree__"
#: arrays of at most this many elements are written into the JSON itself (fewer blobs)
INLINE_MAX = 16
_INLINE_KINDS = "biuf"  # bool, int, uint, float: .tolist() and back is exact
_ARRAY_KINDS = "biufc"


class StateFileError(ValueError):
    """A checkpoint file that is missing, truncated, corrupt or not a plain-state file."""


# --- encoding ------------------------------------------------------------------------------
def _encode(obj: Any, blobs: list[Any], where: str) -> Any:
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, np.generic):  # before float: np.float64 is a float
        if obj.dtype.kind not in _INLINE_KINDS:
            raise TypeError(f"{where}: cannot store a numpy {obj.dtype} scalar")
        return {"__npscalar__": obj.dtype.str, "v": obj.item()}
    if isinstance(obj, (bool, int, float)):
        return obj
    if isinstance(obj, th.Tensor):
        blobs.append(obj.detach().cpu().contiguous().clone())
        return {"__tensor__": len(blobs) - 1}
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            return {"__objarray__": list(obj.shape), "items": [_encode(x, blobs, f"{where}[{i}]")
                                                                for i, x in enumerate(obj.ravel())]}
        if obj.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"{where}: cannot store a numpy array of dtype {obj.dtype}")
        if obj.size <= INLINE_MAX and obj.dtype.kind in _INLINE_KINDS:
            return {"__nd__": obj.dtype.str, "shape": list(obj.shape), "data": obj.ravel().tolist()}
        blobs.append(np.ascontiguousarray(obj))
        return {"__array__": len(blobs) - 1}
    if isinstance(obj, dict):
        tag = "__odict__" if isinstance(obj, OrderedDict) else "__dict__"
        return {tag: [[_encode(k, blobs, f"{where} key"), _encode(v, blobs, f"{where}[{k!r}]")]
                      for k, v in obj.items()]}
    if isinstance(obj, deque):
        return {"__deque__": [_encode(x, blobs, f"{where}[{i}]") for i, x in enumerate(obj)],
                "maxlen": obj.maxlen}
    if type(obj) is tuple:  # not namedtuples: they would come back as plain tuples
        return {"__tuple__": [_encode(x, blobs, f"{where}[{i}]") for i, x in enumerate(obj)]}
    if type(obj) is list:
        return [_encode(x, blobs, f"{where}[{i}]") for i, x in enumerate(obj)]
    raise TypeError(f"{where}: cannot store a {type(obj).__module__}.{type(obj).__qualname__} "
                    "in a plain-state file")


def _decode(node: Any, blobs: list[Any]) -> Any:
    if isinstance(node, list):
        return [_decode(x, blobs) for x in node]
    if not isinstance(node, dict):
        return node
    if "__tensor__" in node:
        b = blobs[node["__tensor__"]]
        return b if isinstance(b, th.Tensor) else th.from_numpy(b)
    if "__array__" in node:
        return blobs[node["__array__"]]  # a fresh array (npz) or a view of a fresh tensor's bytes
    if "__nd__" in node:
        return np.array(node["data"], dtype=np.dtype(node["__nd__"])).reshape(node["shape"])
    if "__npscalar__" in node:
        return np.array(node["v"], dtype=np.dtype(node["__npscalar__"]))[()]
    if "__objarray__" in node:
        out = np.empty(len(node["items"]), dtype=object)
        for i, x in enumerate(node["items"]):
            out[i] = _decode(x, blobs)
        return out.reshape(node["__objarray__"])
    if "__dict__" in node:
        return {_key(k, blobs): _decode(v, blobs) for k, v in node["__dict__"]}
    if "__odict__" in node:
        return OrderedDict((_key(k, blobs), _decode(v, blobs)) for k, v in node["__odict__"])
    if "__tuple__" in node:
        return tuple(_decode(x, blobs) for x in node["__tuple__"])
    if "__deque__" in node:
        return deque((_decode(x, blobs) for x in node["__deque__"]), maxlen=node["maxlen"])
    raise ValueError(f"unknown node {sorted(node)}")


def _key(node: Any, blobs: list[Any]) -> Any:
    """A dict key; str keys interned, so that equal keys are one object again (as before saving: a
    state dict pickled again by ``torch.save`` then has the same bytes)."""
    k = _decode(node, blobs)
    return sys.intern(k) if isinstance(k, str) else k


def _tree_json(tree: Any, blobs: list[Any]) -> str:
    return json.dumps({"format": FORMAT, "tree": _encode(tree, blobs, "state")}, separators=(",", ":"))


def _tree_from_json(text: str, blobs: list[Any], path: Path) -> Any:
    doc = json.loads(text)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise StateFileError(f"{path}: not a {FORMAT} file")
    return _decode(doc["tree"], blobs)


def _write_atomic(path: Path, write: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        write(f)
    os.replace(tmp, path)


# --- .npz container ------------------------------------------------------------------------
def save_npz(path: str | Path, tree: Any) -> None:
    """Write state ``tree`` to ``path`` as one ``.npz`` (no pickled objects in it)."""
    blobs: list[Any] = []
    text = _tree_json(tree, blobs)
    for b in blobs:
        if isinstance(b, th.Tensor) and b.dtype not in _NUMPY_TORCH:
            raise TypeError(f"state: cannot store a torch {b.dtype} tensor in a .npz")
    arrays = {f"b{i}": (b.numpy() if isinstance(b, th.Tensor) else b) for i, b in enumerate(blobs)}
    arrays[TREE_KEY] = np.frombuffer(text.encode(), dtype=np.uint8)
    _write_atomic(Path(path), lambda f: np.savez(f, **arrays))


#: Largest checkpoint file [bytes], on disk and inflated: a seed's state holds its replay buffer (at most
#: 1 000 000 transitions of ~100 B, armrepro.validation.bounds.BUFFER_MAX), its networks (at most ~320 MiB)
#: and their Adam moments, well below this.
STATE_MAX_BYTES = 4 << 30


def _check_received(path: Path) -> None:
    """StateFileError unless ``path`` is a regular file whose size, and its zip entries' inflated total (torch
    and npz files are zip archives), stay within :data:`STATE_MAX_BYTES`; nothing is inflated to check."""
    from armrepro.validation.files import ReceivedFileError, check_received

    try:
        check_received(path, STATE_MAX_BYTES, "a checkpoint file")
    except ReceivedFileError as err:
        raise StateFileError(str(err)) from None
    except OSError:
        return  # the loader reports a missing file in its own words
    try:
        with zipfile.ZipFile(path) as z:
            inflated = sum(i.file_size for i in z.infolist())
    except (OSError, zipfile.BadZipFile, ValueError):
        return  # not a zip (or a damaged one): the loader says so
    if inflated > STATE_MAX_BYTES:
        raise StateFileError(f"{path}: inflates to {inflated / (1 << 30):.1f} GiB, more than the "
                             f"{STATE_MAX_BYTES >> 30} GiB a checkpoint file can be: refused before decompression")


def load_npz(path: str | Path) -> Any:
    """The state tree of a :func:`save_npz` file, read with ``allow_pickle=False`` (bounded:
    :func:`_check_received`)."""
    path = Path(path)
    _check_received(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if TREE_KEY not in z.files:
                raise StateFileError(f"{path}: no {TREE_KEY!r} entry: not a {FORMAT} file")
            text = z[TREE_KEY].tobytes().decode()
            n = sum(1 for name in z.files if name != TREE_KEY)
            blobs: list[Any] = [z[f"b{i}"] for i in range(n)]
        return _tree_from_json(text, blobs, path)
    except StateFileError:
        raise
    except (OSError, EOFError, ValueError, KeyError, IndexError, TypeError, zipfile.BadZipFile) as err:
        raise StateFileError(f"{path}: unreadable checkpoint file ({type(err).__name__}: {err})") from None


# --- torch.save container ------------------------------------------------------------------
def save_torch(path: str | Path, tree: Any) -> None:
    """Write state ``tree`` to ``path`` with ``torch.save``; only tensors, str and ints in the pickle."""
    blobs: list[Any] = []
    text = _tree_json(tree, blobs)
    raw = [b if isinstance(b, th.Tensor) else th.from_numpy(b.reshape(-1).view(np.uint8).copy())
           for b in blobs]
    arrays = {str(i): {"dtype": b.dtype.str, "shape": list(b.shape)}
              for i, b in enumerate(blobs) if isinstance(b, np.ndarray)}
    doc = {"format": FORMAT, "tree": text, "arrays": json.dumps(arrays), "blobs": raw}
    _write_atomic(Path(path), lambda f: th.save(doc, f))


def load_torch(path: str | Path) -> Any:
    """The state tree of a :func:`save_torch` file, read with ``torch.load(weights_only=True)`` (bounded:
    :func:`_check_received`)."""
    path = Path(path)
    _check_received(path)
    try:
        doc = th.load(path, map_location="cpu", weights_only=True)
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise StateFileError(f"{path}: not a {FORMAT} file")
        blobs: list[Any] = list(doc["blobs"])
        for i, spec in json.loads(doc["arrays"]).items():
            b = blobs[int(i)]
            blobs[int(i)] = b.numpy().view(np.dtype(spec["dtype"])).reshape(spec["shape"])
        return _tree_from_json(doc["tree"], blobs, path)
    except StateFileError:
        raise
    except Exception as err:  # noqa: BLE001  torch raises UnpicklingError, RuntimeError, EOFError, ...
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise StateFileError(f"{path}: unreadable checkpoint file ({type(err).__name__}: {first})") from None


_NUMPY_TORCH = {th.bool, th.uint8, th.int8, th.int16, th.int32, th.int64, th.float16, th.float32, th.float64,
                th.complex64, th.complex128}

__all__ = ["FORMAT", "StateFileError", "load_npz", "load_torch", "save_npz", "save_torch"]
