"""What a run *is*: its config hash, the fingerprint of the code that trains it, and its variant.

A finished run is reused only when both its config hash and its code fingerprint match the ones
the same command gives now (see ``armrepro.runs.driver``):

* :func:`config_hash` covers every config value that can change a result (not the progress bar,
  the output root or the stale-run policy);
* :func:`code_fingerprint` covers the source of every module that decides a result (``arm/``,
  ``task/``, ``rl/``, ``batched/``, the run driver and its backends, the evaluation, the config
  schema and the algorithm registry) and the versions of the numeric libraries;
* :func:`variant_of` names the settings in which a config differs from its profile's defaults.
  They are part of the run's directory (``armrepro.runs.layout``), so two configs never share one.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from armrepro.config import HER_ONLY_KEYS, NON_RESULT_KEYS, Config
from armrepro.runs import layout

#: Keys that have their own level in the run's path (so they are not part of its variant).
PATH_KEYS = ("algo.name", "her.enabled", "strength", "seed", "backend", "profile.name")
#: Packages (directories of ``armrepro``) and modules whose source decides a run's results.
FINGERPRINT_SOURCES = ("arm", "task", "rl", "batched", "config", "algorithms.py", "runs/driver.py",
                       "runs/backends.py", "runs/schedule.py", "runs/evaluation.py")
#: Libraries whose version decides a run's results.
FINGERPRINT_LIBRARIES = ("numpy", "numba", "torch", "stable_baselines3", "gymnasium")


def config_dict(cfg: Config) -> dict[str, Any]:
    """The config as plain JSON-able data (enums as strings)."""
    return json.loads(json.dumps(asdict(cfg), default=str))


def result_dict(cfg: Config) -> dict[str, Any]:
    """The config values that can change a result (without HER, the relabelling settings cannot).

    ``algo.kwargs`` (an algorithm's own keyword arguments) is left out when it is empty, as for DDPG
    and TD3, whose runs were hashed before the field existed.
    """
    out = {k: v for k, v in config_dict(cfg).items() if k not in NON_RESULT_KEYS}
    if not cfg.her.enabled:
        out["her"] = {k: v for k, v in out["her"].items() if k not in HER_ONLY_KEYS}
    if not out["algo"].get("kwargs"):
        out["algo"] = {k: v for k, v in out["algo"].items() if k != "kwargs"}
    return out


def config_hash(cfg: Config) -> str:
    """Stable hash of every config value that affects the results."""
    return hashlib.sha256(json.dumps(result_dict(cfg), sort_keys=True).encode()).hexdigest()[:16]


def run_key(cfg: Config) -> layout.RunKey:
    """Grid coordinates of the run described by ``cfg``."""
    return layout.RunKey(str(cfg.algo.name), bool(cfg.her.enabled), float(cfg.strength), int(cfg.seed))


# --- code ---------------------------------------------------------------------------------------
def _package_root() -> Path:
    return Path(__file__).resolve().parents[1]  # src/armrepro (this file: src/armrepro/runs/identity.py)


def source_files(root: Path | None = None, names: Sequence[str] = FINGERPRINT_SOURCES) -> list[Path]:
    """The source files of ``names`` (modules and packages under ``root``, default: the code fingerprint's), sorted."""
    root = _package_root() if root is None else Path(root)
    files: list[Path] = []
    for name in names:
        p = root / name
        if p.is_dir():
            files += [f for f in p.rglob("*.py") if "__pycache__" not in f.parts]
        elif p.is_file():
            files.append(p)
    return sorted(files, key=lambda f: f.relative_to(root).as_posix())


def sources_digest(root: Path | None = None) -> str:
    """sha256 over the relative path and bytes of every fingerprinted source file."""
    root = _package_root() if root is None else Path(root)
    h = hashlib.sha256()
    for f in source_files(root):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def numeric_versions() -> dict[str, str]:
    """Versions of the libraries in :data:`FINGERPRINT_LIBRARIES`."""
    import importlib.metadata as md

    names = {"stable_baselines3": "stable-baselines3"}
    return {lib: md.version(names.get(lib, lib)) for lib in FINGERPRINT_LIBRARIES}


@functools.cache
def code_fingerprint() -> dict[str, Any]:
    """{"id": short hash, "sources": digest of the source, "libraries": versions} of this process's code."""
    sources, libs = sources_digest(), numeric_versions()
    ident = hashlib.sha256(json.dumps({"sources": sources, "libraries": libs}, sort_keys=True).encode())
    return {"id": ident.hexdigest()[:16], "sources": sources[:16], "libraries": libs}


def stale_reason(done: dict[str, Any], chash: str) -> str | None:
    """Why a finished run (its done.json) is stale for config hash ``chash`` and this code; None if it is not."""
    if done.get("config_hash") != chash:
        return f"trained with another config (hash {done.get('config_hash')}, now {chash})"
    from armrepro.runs.equivalence import same_code

    fp = code_fingerprint()["id"]
    if not same_code(done.get("code_fingerprint"), fp):
        return f"trained by other code (fingerprint {done.get('code_fingerprint')}, now {fp})"
    return None


def library_versions() -> dict[str, str]:
    """Versions of the libraries that determine the numbers, plus the git commit if known."""
    import pandas as pd

    from armrepro.version import __version__

    v = {"python": sys.version.split()[0], "armrepro": __version__, **numeric_versions(),
         "pandas": pd.__version__}
    try:
        root = _package_root().parents[1]
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5, check=False).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=False).stdout.strip()
        if commit:
            v["git_commit"] = commit + ("-dirty" if dirty else "")
        if commit and dirty:  # which uncommitted change: a digest of the diff against HEAD (tracked files)
            diff = subprocess.run(["git", "-C", str(root), "diff", "HEAD", "--binary"], capture_output=True,
                                  timeout=10, check=False).stdout
            v["git_diff_sha256"] = hashlib.sha256(diff).hexdigest()[:16]
    except (OSError, subprocess.SubprocessError):
        pass
    return v


# --- variants -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """The settings in which a run's config differs from its profile's defaults (none: ``name`` None)."""

    name: str | None
    settings: dict[str, Any] = field(default_factory=dict)
    readings: tuple[str, ...] = ()  # the readings that name it (active_readings)
    extra: dict[str, Any] = field(default_factory=dict)  # settings beyond those readings


_NAME_OK = re.compile(r"[A-Za-z0-9_.=,+\-]+")
MAX_READABLE = 64  # longer variant names become variant-<hash>


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as {"a.b": value}; lists stay values."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float, str)) or v is None:
        return "null" if v is None else str(v)
    return json.dumps(v, separators=(",", ":"))


def variant_name(settings: dict[str, Any]) -> str | None:
    """``key=value,...`` when short and path-safe, else ``variant-<hash>``; None for no settings."""
    if not settings:
        return None
    name = ",".join(f"{k}={_fmt(v)}" for k, v in sorted(settings.items()))
    if len(name) <= MAX_READABLE and _NAME_OK.fullmatch(name):
        return name
    return "variant-" + hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]


@functools.lru_cache(maxsize=256)
def _defaults_flat(profile: str, algo: str, her: bool, backend: str,
                   readings: tuple[str, ...] = ()) -> dict[str, Any]:
    """The defaults of a profile, algorithm, HER choice and backend (one the default backend rejects: SAC), flat."""
    from armrepro.config import compose_config

    overrides = [f"profile={profile}", f"algo={algo}", f"her={'true' if her else 'false'}", f"backend={backend}"]
    if readings:
        overrides.append(f"reading=[{','.join(readings)}]")
    return flatten(result_dict(compose_config(overrides)))


def _diff(ours: dict[str, Any], ref: dict[str, Any]) -> dict[str, Any]:
    return {k: ours.get(k) for k in sorted(set(ours) | set(ref)) if k not in PATH_KEYS and ours.get(k) != ref.get(k)}


def active_readings(cfg: Config) -> tuple[str, ...]:
    """The readings of ``cfg`` that change something for its profile, algorithm and HER choice, sorted.

    ``shared-hparams`` changes nothing for TD3 and ``relabel-penalty`` nothing without HER: such runs
    are the baseline's (same hash, same directory), so a readings study reuses them.
    """
    key = (str(cfg.profile.name), str(cfg.algo.name), bool(cfg.her.enabled), str(cfg.backend))
    base = _defaults_flat(*key)
    return tuple(r for r in sorted(cfg.readings) if cfg.readings[r] and _defaults_flat(*key, (r,)) != base)


def variant_of(cfg: Config) -> Variant:
    """The settings of ``cfg`` that differ from the defaults of its profile, algorithm and HER choice.

    Named ``reading=<a>+<b>`` by the readings that change something (:func:`active_readings`), followed
    by ``,key=value...`` for any setting beyond them; else by the settings alone.
    """
    ours = flatten(result_dict(cfg))
    key = (str(cfg.profile.name), str(cfg.algo.name), bool(cfg.her.enabled), str(cfg.backend))
    diff = _diff(ours, _defaults_flat(*key))
    active = active_readings(cfg)
    if not active:
        return Variant(variant_name(diff), diff)
    extra = _diff(ours, _defaults_flat(*key, active))
    name = "reading=" + "+".join(active)
    if extra:
        rest = variant_name(extra)
        name = f"{name},{rest}" if rest and not rest.startswith("variant-") else str(variant_name(diff))
    if len(name) > 2 * MAX_READABLE:
        name = str(variant_name(diff))
    return Variant(name, diff, active, extra)


def runs_root_of(cfg: Config) -> Path:
    """Directory holding the runs of ``cfg``'s backend and variant: ``out_root/<backend>[/<variant>]``."""
    return layout.variant_root(cfg.out_root, str(cfg.backend), variant_of(cfg).name)


def run_dir_of(cfg: Config) -> Path:
    """Directory of the run ``cfg`` describes: ``runs_root_of(cfg)/algo=…/her=…/strength=…/seed=…``."""
    return runs_root_of(cfg) / run_key(cfg).relpath


def run_dir_for(profile: str, backend: str, algo: str, her: str | bool, strength: str | float, seed: str | int,
                overrides: Sequence[str] = (), out_root: str | Path | None = None) -> Path:
    """The directory ``python -m armrepro profile=… backend=… algo=… her=… strength=… seed=… [overrides]``
    trains into (:func:`run_dir_of` of that config): the fields in the training overrides' spelling
    (``her=true``, ``strength=1``); ``out_root`` defaults to the config's (``outputs/runs/<profile>``).

    Raises Hydra's or :class:`armrepro.config.ConfigError`'s exception for a value training would reject.
    """
    from armrepro.cli.overrides import path_override
    from armrepro.config import compose_config

    ovs = [f"profile={profile}", f"backend={backend}", f"algo={algo}", f"her={her}", f"strength={strength}",
           f"seed={seed}", *([] if out_root is None else [path_override("out_root", out_root)])]
    return run_dir_of(compose_config([*ovs, *overrides]))


def claim_variant(cfg: Config) -> Variant:
    """Record the variant of ``cfg`` under its out_root (``<variant>/variant.json``); error on a clash."""
    v = variant_of(cfg)
    if v.name is None:
        return v
    path = runs_root_of(cfg) / layout.VARIANT_FILE
    record = {"variant": v.name, "profile": str(cfg.profile.name), "settings": v.settings,
              "readings": list(v.readings), "extra": v.extra}
    # a variant named by readings may set other values per condition (a reading of DDPG's values):
    # what must agree is the readings and any setting beyond them
    same = ("readings", "extra") if v.readings else ("settings",)
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if old is not None and any(old.get(k) != json.loads(json.dumps(record[k])) for k in same):
            raise ValueError(f"{path} records other settings for variant {v.name!r}: {old.get('settings')} "
                             f"(this run: {v.settings}); remove that directory or choose another out_root")
        return v
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")  # sweep jobs may claim it at the same time
    tmp.write_text(json.dumps(record, indent=2, sort_keys=True))
    tmp.replace(path)
    return v


__all__ = ["FINGERPRINT_LIBRARIES", "FINGERPRINT_SOURCES", "NON_RESULT_KEYS", "PATH_KEYS", "Variant",
           "active_readings", "claim_variant", "code_fingerprint", "config_dict", "config_hash", "flatten", "library_versions",
           "result_dict", "run_dir_for", "run_dir_of", "run_key", "runs_root_of", "stale_reason", "source_files", "sources_digest", "variant_name",
           "variant_of"]
