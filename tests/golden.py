"""Record (or recompute) the smoke profile's learning curves and weights of both backends.

    python tests/golden.py record     # adds this machine's record to tests/data/golden_smoke.json
                                      # (a new kind of CPU, or a deliberate behaviour change)

``tests/test_golden.py`` trains the same runs again and compares them bit for bit with the
record of this kind of machine, so a refactor that claims "behaviour unchanged" is checked, not
assumed. Bits depend on the CPU: torch and MKL pick kernels by instruction set (AVX2, AVX-512),
whose float sums differ in the last bits, and the drift compounds over training. So the file holds
one record per kind of machine (CPU model and torch's CPU capability); on a machine with none the
test compares with the first record within a tolerance instead (counts exact, floats to 1 %, weights
not compared). Runs are found by their ``done.json`` and identified by the (algo, her, strength,
seed) of their ``config.yaml``, so the check does not depend on the run-directory layout.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pandas as pd
import torch
import yaml

DATA = Path(__file__).resolve().parent / "data" / "golden_smoke.json"
#: learning-curve columns that are measurements of the machine, not results
COST_COLUMNS = ("wall_s", "cpu_s")
BACKENDS = ("sb3", "batched")
FLOAT_RTOL = 1e-2  # across kinds of machine: 2026-12-23, AMD EPYC (AVX2) against the Xeon record, max 1.7e-3


def machine_kind() -> dict[str, str]:
    """What the bits of a run depend on: the CPU model and the instruction set torch dispatches to."""
    from armrepro.publish.publish import machine

    return {"cpu": machine()["cpu"], "torch_cpu_capability": torch.backends.cpu.get_cpu_capability()}


def matches(rec: dict[str, Any], kind: dict[str, str]) -> bool:
    """Whether record ``rec`` was made on this kind of machine (a record without a capability: the CPU alone)."""
    return rec["cpu"] == kind["cpu"] and rec.get("torch_cpu_capability") in (None, kind["torch_cpu_capability"])


def load() -> list[dict[str, Any]]:
    """The records of the golden file, the reference (oldest) first."""
    return json.loads(DATA.read_text())["records"]


def close(ref: Any, now: Any) -> bool:
    """Two learning-curve values equal across machines: floats to ``FLOAT_RTOL``, everything else exactly."""
    if isinstance(ref, float) and isinstance(now, float):
        return math.isclose(ref, now, rel_tol=FLOAT_RTOL, abs_tol=1e-9)
    return ref == now


def train_smoke(out_root: Path, backend: str) -> None:
    """The smoke grid of ``backend`` into ``out_root`` (the README's sweep command)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "armrepro", "-m", "profile=smoke", f"backend={backend}",
           f"out_root={out_root}"]
    subprocess.run(cmd, check=True, env=env, capture_output=True, text=True, timeout=1200)


def weights_digest(model_zip: Path) -> dict[str, str]:
    """sha256 of every tensor of the SB3 policy in ``model_zip`` (read with weights_only=True)."""
    with zipfile.ZipFile(model_zip) as z:
        state = torch.load(io.BytesIO(z.read("policy.pth")), weights_only=True, map_location="cpu")
    return {k: hashlib.sha256(v.detach().contiguous().numpy().tobytes()).hexdigest()[:20]
            for k, v in sorted(state.items())}


def collect(out_root: Path) -> dict[str, dict]:
    """{"algo/her/strength/seed": {"curve": rows without cost columns, "weights": digests}}."""
    out = {}
    for done in sorted(Path(out_root).rglob("done.json")):
        rd = done.parent
        c = yaml.safe_load((rd / "config.yaml").read_text())
        key = f"{c['algo']['name']}/{c['her']['enabled']}/{float(c['strength'])}/{int(c['seed'])}"
        curve = pd.read_csv(rd / "learning_curve.csv").drop(columns=list(COST_COLUMNS))
        out[key] = {"curve": json.loads(curve.to_json(orient="records", double_precision=15)),
                    "weights": weights_digest(rd / "model.zip")}
    return out


def record(tmp: Path) -> dict:
    """Train both backends' smoke grids under ``tmp`` and collect them."""
    result = {}
    for b in BACKENDS:
        train_smoke(tmp / b, b)
        result[b] = collect(tmp / b)
    return result


if __name__ == "__main__" and sys.argv[1:] == ["record"]:
    import tempfile

    kind = machine_kind()
    with tempfile.TemporaryDirectory() as d:
        data = record(Path(d))
    records = [r for r in (load() if DATA.is_file() else []) if not matches(r, kind)]
    DATA.write_text(json.dumps({"records": [*records, {**kind, **data}]}, indent=1, sort_keys=True))
    print(f"wrote {DATA} for {kind}: " + ", ".join(f"{b} {len(v)} runs" for b, v in data.items()))
