"""Where every artifact of a run lives: the one place that knows the on-disk layout.

A run directory is ``<out_root>/<backend>[/<variant>]/algo=<name>/her=<True|False>/strength=<s>/seed=<n>``
with ``out_root = outputs/runs/<profile>`` by default, so runs of different profiles or backends
never overwrite each other. ``<variant>`` names the settings in which the run's config
differs from its profile's defaults (``armrepro.runs.identity.variant_of``; absent for the defaults),
with a ``variant.json`` beside it that lists them. Stages find runs only through this module.
Tools that derive files from a run (replay, export) write them under ``outputs/<kind>/`` with the
run's path mirrored (:func:`derived_dir`), never into the run tree; a run path typed in the users'
spelling (``her=true/strength=1``) is resolved by :func:`resolve_run_path`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from armrepro.paths import RUNS_DIR

CONFIG_FILE = "config.yaml"
VERSIONS_FILE = "versions.json"
CURVE_FILE = "learning_curve.csv"
MODEL_FILE = "model.zip"
EVAL_LOG_FILE = "final_eval.mcap"
DONE_FILE = "done.json"
TRAIN_LOG_FILE = "train.log"
CHECKPOINT_DIR = "checkpoints"
FINAL_STATE_DIR = "final_state"  # the training state at the end (extra training resumes from it)
VARIANT_FILE = "variant.json"
LOCK_FILE = "run.lock"  # held while a process trains the run (armrepro.runs.lock); removed when it ends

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


# --- runs named by users ------------------------------------------------------------------------
#: A run's four levels as users type them: ``her`` true/false in any case, ``strength`` any number.
_USER_RUN_RE = re.compile(r"algo=(?P<algo>[^/]+)/her=(?P<her>true|false)/strength=(?P<strength>[^/]+)"
                          r"/seed=(?P<seed>\d+)$", re.IGNORECASE)
#: Levels between a runs tree (``outputs/runs``) and a run's four levels: profile, backend (variant optional).
_MIN_PREFIX = 2


def parse_user_relpath(rel: str | Path) -> RunKey | None:
    """RunKey of the last four levels of ``rel`` in a user's spelling (``her=true/strength=1``); None if not."""
    parts = Path(rel).as_posix().rstrip("/").split("/")[-4:]
    m = _USER_RUN_RE.fullmatch("/".join(parts))
    if m is None:
        return None
    try:
        strength = float(m["strength"])
    except ValueError:
        return None
    return RunKey(m["algo"], m["her"].lower() == "true", strength, int(m["seed"]))


def resolve_run_path(path: str | Path, backend: str | None = None) -> Path:
    """The run directory a typed path means: ``path`` itself if it exists, else its layout spelling.

    ``outputs/runs/smoke/sb3/algo=td3/her=true/strength=1/seed=0`` becomes ``.../her=True/strength=1.0/
    seed=0`` (:attr:`RunKey.relpath`); when that is absent too and ``backend`` is given, a path that
    leaves out the backend level (``outputs/runs/smoke/algo=td3/...``) is tried with it. Returns the
    layout spelling (which may not exist) when nothing matches; a path that does not end in a run's
    four levels is returned unchanged.
    """
    path = Path(path)
    if path.is_dir():
        return path
    key = parse_user_relpath(path)
    if key is None:
        return path
    prefix = Path(*path.parts[:-4]) if len(path.parts) > 4 else Path(".")
    canonical = run_dir(prefix, key)
    if not canonical.is_dir() and backend is not None and run_dir(prefix / backend, key).is_dir():
        return run_dir(prefix / backend, key)
    return canonical


def runs_tree_of(run: str | Path) -> Path | None:
    """The runs tree (``<outputs>/runs``) a run directory lies in: its nearest ancestor named ``runs``
    at least profile and backend levels above the run's four levels; None if there is none."""
    for parts in (Path(run).parts, Path(run).resolve().parts):  # as typed first (relative stays relative)
        for i in range(len(parts) - 5 - _MIN_PREFIX, -1, -1):
            if parts[i] == RUNS_DIR:
                return Path(*parts[:i + 1])
    return None


def derived_dir(run: str | Path, kind: str) -> Path:
    """Where a tool writes what it derives from a run, outside the run tree (which DVC tracks):
    ``<outputs>/<kind>/<profile>/<backend>[/<variant>]/algo=…/her=…/strength=…/seed=…``, the run's path
    under ``<outputs>/runs`` mirrored under ``<outputs>/<kind>`` (``kind`` e.g. ``replays``).

    ValueError when the run is not under a runs tree (then the caller needs an explicit output).
    """
    tree = runs_tree_of(run)
    if tree is None:
        raise ValueError(f"{run} is not under an outputs/runs/<profile>/<backend> tree, so there is no default "
                         f"place for its {kind}: name an output (--out)")
    rel = Path(run).relative_to(tree) if Path(run).is_relative_to(tree) else Path(run).resolve().relative_to(tree)
    return tree.parent / kind / rel


def run_dirs(tree: str | Path) -> list[Path]:
    """Every run directory (finished or not) anywhere under ``tree`` (e.g. ``outputs/runs``), sorted."""
    tree = Path(tree)
    if not tree.is_dir():
        return []
    found = {d for d in tree.glob("**/her=*/strength=*/seed=*")
             if d.is_dir() and d.parent.parent.parent.name.startswith("algo=")}
    return sorted(found)


def nearest_runs(tree: str | Path, wanted: str | Path, n: int = 5) -> list[Path]:
    """The ``n`` run directories under ``tree`` whose levels (profile, backend, variant, algo, her,
    strength, seed) differ least from those of ``wanted`` (a run path under ``tree``), closest first."""
    tree = Path(tree)
    try:
        want = Path(wanted).resolve().relative_to(tree.resolve()).parts
    except ValueError:
        want = Path(wanted).parts
    want_prefix, want_run = want[:-4], want[-4:]

    def distance(d: Path) -> tuple[int, str]:
        rel = d.relative_to(tree).parts
        prefix, run = rel[:-4], rel[-4:]
        width = max(len(prefix), len(want_prefix))
        pad = lambda p: tuple(p) + ("",) * (width - len(p))  # noqa: E731
        miss = sum(a != b for a, b in zip(pad(prefix), pad(want_prefix)))
        miss += sum(a.lower() != b.lower() for a, b in zip(run, want_run))
        return miss, d.as_posix()

    return sorted(run_dirs(tree), key=distance)[:n]
