"""The runs a profile's sweep asks for, and which of them are finished with the current config.

The grid is expanded the way Hydra's basic sweeper expands ``conf/sweep/grid.yaml`` (this uses
Hydra's internal sweeper API; hydra-core is pinned < 1.4), so a stage reports on exactly the runs
the profile trains: stale directories of dropped grid values are ignored, and a run whose
``done.json`` carries another config hash counts as unfinished. Runs of either training backend
(``backend=sb3`` or ``batched``, the same algorithm) count.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from armrepro.config import CONFIG_MODULE, VERSION_BASE, Backend, Config, normalize_overrides, to_config
from armrepro.runs import layout
from armrepro.runs.train import config_hash, run_key


@dataclass(frozen=True)
class GridRun:
    """One run of the grid with the config it must have been trained with (by either backend)."""

    key: layout.RunKey
    config: Config
    config_hash: str
    accepted_hashes: tuple[str, ...] = ()  # the config's hash under every training backend

    @staticmethod
    def of(c: Config) -> "GridRun":
        """The grid entry of config ``c``: a run trained by any backend with this config counts."""
        hashes = tuple(config_hash(dataclasses.replace(c, backend=b)) for b in Backend)
        return GridRun(run_key(c), c, config_hash(c), hashes)


def expand_grid(profile: str, overrides: list[str] | None = None) -> list[GridRun]:
    """Every run of ``profile``'s sweep (plus ``overrides``, e.g. ``["seed=0,1"]``), sorted."""
    from hydra import compose, initialize_config_module
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    base = [f"profile={profile}"]
    GlobalHydra.instance().clear()
    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        cfg = compose("config", overrides=base, return_hydra_config=True)
        params = {str(k): str(v) for k, v in cfg.hydra.sweeper.params.items()}
        for ov in normalize_overrides(overrides or []):
            k, v = ov.split("=", 1)
            params[k] = v
        parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
        jobs = BasicSweeper.split_arguments(parsed, None)[0]
        by_condition: dict[tuple[str, ...], Config] = {}
        runs = []
        for job in jobs:
            seed_ov = [o for o in job if o.startswith("seed=")]
            cond = tuple(o for o in job if not o.startswith("seed="))
            if cond not in by_condition:  # one composition per condition: seeds only change `seed`
                by_condition[cond] = to_config(compose("config", overrides=[*base, *cond]))
            seed = int(seed_ov[0].split("=", 1)[1]) if seed_ov else by_condition[cond].seed
            c = dataclasses.replace(by_condition[cond], seed=seed)
            runs.append(GridRun.of(c))
    return sorted(runs, key=lambda r: (r.key.algo, r.key.her, r.key.strength, r.key.seed))


def split_finished(runs: list[GridRun], out_root: str | Path) -> tuple[list[GridRun], list[tuple[GridRun, str]]]:
    """(finished runs, [(unfinished run, reason)]) given the run directories under ``out_root``."""
    done, missing = [], []
    for r in runs:
        path = layout.artifact(out_root, r.key, layout.DONE_FILE)
        if not path.exists():
            reason = "not started" if not layout.run_dir(out_root, r.key).exists() else "unfinished"
            missing.append((r, reason))
            continue
        try:
            h = json.loads(path.read_text()).get("config_hash")
        except (OSError, json.JSONDecodeError):
            h = None
        if h not in r.accepted_hashes:
            missing.append((r, f"trained with another config (hash {h}, expected one of {r.accepted_hashes})"))
        else:
            done.append(r)
    return done, missing
