"""An SB3 ``model.zip`` read without unpickling anything: the policy weights and plain counters only.

SB3's own ``load`` cloudpickles entries of the zip's ``data`` JSON, and a ``policy.pth`` may hold
any pickle; so a ``model.zip`` from someone else could run code when opened that way. Here only
``policy.pth`` is read, with ``torch.load(weights_only=True)`` (tensors only), and only the plain
integers of :data:`COUNTERS` are taken from ``data``, parsed as JSON.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any


#: Largest ``model.zip`` [bytes] read at all (the paper's is about 0.15 MB; SB3 stores it uncompressed).
MODEL_ZIP_MAX_BYTES = 1 << 30
#: Largest uncompressed ``policy.pth`` [bytes]: every network the config bounds allow fits (the paper's
#: are 0.14 MB; armrepro.validation.bounds: at most 8 layers of 1024 units and 4 critics, ~320 MiB).
POLICY_MAX_BYTES = 512 << 20
#: Largest uncompressed ``data`` entry [bytes] (SB3 writes about 8 KiB).
DATA_MAX_BYTES = 16 << 20


class ControllerLoadError(ValueError):
    """A ``model.zip`` whose weights cannot be read safely, or do not fit the run's config."""


#: the only entry of an SB3 ``model.zip`` that is loaded: the policy's state dict
POLICY_ENTRY = "policy.pth"
#: plain-int counters taken from the zip's ``data`` JSON (parsed as JSON only; pickled entries are ignored)
COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")


def read_model_zip(path: str | Path) -> tuple[dict[str, Any], dict[str, int]]:
    """(policy state dict, plain counters) of an SB3 ``model.zip``, read without unpickling anything.

    ``policy.pth`` is read with ``torch.load(weights_only=True)`` (tensors only); of the ``data``
    entry, which SB3's own ``load`` partly cloudpickles, only the plain integers of :data:`COUNTERS`
    are used. Raises :class:`ControllerLoadError` naming the file for anything else, and before reading
for a file that is not a regular file or too large, or an entry that would inflate beyond its cap.
    """
    import torch as th

    from armrepro.validation.files import ReceivedFileError, check_received

    path = Path(path)
    try:
        check_received(path, MODEL_ZIP_MAX_BYTES, "a model.zip")
    except ReceivedFileError as err:
        raise ControllerLoadError(str(err)) from None
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            if POLICY_ENTRY not in names:
                raise ControllerLoadError(f"{path}: no {POLICY_ENTRY} entry: not a model.zip saved by SB3")
            for name, limit in ((POLICY_ENTRY, POLICY_MAX_BYTES), ("data", DATA_MAX_BYTES)):
                size = z.getinfo(name).file_size if name in names else 0
                if size > limit:  # the declared size: zipfile never inflates an entry beyond it
                    raise ControllerLoadError(f"{path}: its {name} entry inflates to {size / (1 << 20):.0f} MiB, more "
                                              f"than the {limit >> 20} MiB it can be: refused before decompression")
            raw = z.read(POLICY_ENTRY)
            data = z.read("data") if "data" in names else b"{}"
    except ControllerLoadError:
        raise
    except (OSError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile, ValueError) as err:
        raise ControllerLoadError(f"{path}: unreadable model.zip ({type(err).__name__}: {err})") from None
    try:
        state = th.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001  UnpicklingError (not plain weights), RuntimeError, EOFError, ...
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise ControllerLoadError(f"{path}: {POLICY_ENTRY} is not a plain weights file, refused "
                                  f"({type(err).__name__}: {first})") from None
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, th.Tensor)
                                              for k, v in state.items()):
        raise ControllerLoadError(f"{path}: {POLICY_ENTRY} is not a state dict of tensors")
    try:
        meta = json.loads(data.decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ControllerLoadError(f"{path}: its 'data' entry is not JSON ({err})") from None
    counters = {n: meta[n] for n in COUNTERS
                if isinstance(meta, dict) and type(meta.get(n)) is int}
    return state, counters


__all__ = ["COUNTERS", "DATA_MAX_BYTES", "MODEL_ZIP_MAX_BYTES", "POLICY_ENTRY", "POLICY_MAX_BYTES",
           "ControllerLoadError", "read_model_zip"]
