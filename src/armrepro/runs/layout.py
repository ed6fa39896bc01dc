"""Where every artifact of a run lives: the one place that knows the on-disk layout.

A run directory is ``<out_root>/<backend>[/<variant>]/algo=<name>/her=<True|False>/strength=<s>/seed=<n>``
with ``out_root = outputs/runs/<profile>`` by default, so runs of different profiles or backends
never overwrite each other. ``<variant>`` names the settings in which the run's config
differs from its profile's defaults (``armrepro.runs.identity.variant_of``; absent for the defaults),
with a ``variant.json`` beside it that lists them. Stages find runs only through this module.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

CONFIG_FILE = "config.yaml"
VERSIONS_FILE = "versions.json"
CURVE_FILE = "learning_curve.csv"
MODEL_FILE = "model.zip"
EVAL_LOG_FILE = "final_eval.mcap"
DONE_FILE = "done.json"
TRAIN_LOG_FILE = "train.log"
CHECKPOINT_DIR = "checkpoints"
VARIANT_FILE = "variant.json"

_RUN_RE = re.compile(r"algo=(?P<algo>[^/]+)/her=(?P<her>True|False)/strength=(?P<strength>[^/]+)/seed=(?P<seed>\d+)$")


@dataclass(frozen=True)
class RunKey:
    """The four coordinates of a run in the study's grid."""

    algo: str
    her: bool
    strength: float
    seed: int

    @property
    def condition(self) -> str:
        """Algorithm label as in the paper: DDPG, DDPG-HER, TD3, TD3-HER."""
        from armrepro.algorithms import condition_label

        return condition_label(self.algo, self.her)

    @property
    def relpath(self) -> str:
        """Directory of the run relative to the runs root."""
        return f"algo={self.algo}/her={self.her}/strength={float(self.strength)}/seed={self.seed}"


def variant_root(out_root: str | Path, backend: str = "sb3", variant: str | None = None) -> Path:
    """Directory holding the runs of a backend and variant: ``out_root/<backend>[/<variant>]``."""
    root = Path(out_root) / str(backend)
    return root / variant if variant else root


def run_dir(root: str | Path, key: RunKey) -> Path:
    """Directory of one run under a runs root (a :func:`variant_root`): ``root / key.relpath``."""
    return Path(root) / key.relpath


def parse_run_dir(path: str | Path, out_root: str | Path) -> RunKey:
    """RunKey of a run directory under ``out_root``; ValueError if it does not follow the layout."""
    rel = Path(path).resolve().relative_to(Path(out_root).resolve()).as_posix()
    m = _RUN_RE.fullmatch(rel)
    if m is None:
        raise ValueError(f"{path} is not a run directory (expected {_RUN_RE.pattern} under {out_root})")
    return RunKey(m["algo"], m["her"] == "True", float(m["strength"]), int(m["seed"]))


def find_runs(out_root: str | Path) -> list[RunKey]:
    """All run directories under ``out_root`` (finished or not), sorted."""
    root = Path(out_root)
    keys = []
    for d in root.glob("algo=*/her=*/strength=*/seed=*"):
        if d.is_dir():
            try:
                keys.append(parse_run_dir(d, root))
            except ValueError:
                continue
    return sorted(keys, key=lambda k: (k.algo, k.her, k.strength, k.seed))


def artifact(out_root: str | Path, key: RunKey, name: str) -> Path:
    """Path of a named artifact (one of the *_FILE constants) of a run."""
    return run_dir(out_root, key) / name


def is_finished(out_root: str | Path, key: RunKey) -> bool:
    """True when the run wrote its done.json (written last)."""
    return artifact(out_root, key, DONE_FILE).exists()
