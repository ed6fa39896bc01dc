"""The runs a profile's sweep asks for, and which of them are finished with the current config and code.

The grid is expanded the way Hydra's basic sweeper expands ``conf/sweep/grid.yaml``
(:func:`armrepro.study.sweep.split_jobs`, the one expansion of a sweep), so a stage reports on exactly the runs the
profile trains, in the directories the run driver puts them in (backend and variant included).
A finished run whose config hash or code fingerprint differs from what the current code gives is
*stale*: stages refuse it unless told to accept it. A run whose directory is locked
(``armrepro.runs.lock``: a process is training it now) is *locked*: no stage reads it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from armrepro.config import CONFIG_MODULE, VERSION_BASE, Config, normalize_overrides, to_config
from armrepro.runs import layout, lock
from armrepro.runs.done_record import BadDoneFile, read_done
from armrepro.runs.identity import config_hash, run_dir_of, run_key, stale_reason
from armrepro.study.sweep import split_jobs


@dataclass(frozen=True)
class GridRun:
    """One run of the grid: the config it must be trained with and the directory it lives in."""

    key: layout.RunKey
    config: Config
    config_hash: str
    run_dir: Path

    @staticmethod
    def of(c: Config) -> "GridRun":
        """The grid entry of config ``c`` (its directory from ``identity.run_dir_of``)."""
        return GridRun(run_key(c), c, config_hash(c), run_dir_of(c))


def expand_grid(profile: str, overrides: list[str] | None = None) -> list[GridRun]:
    """Every run of ``profile``'s sweep (plus ``overrides``, e.g. ``["seed=0,1", "backend=batched"]``), sorted.

    Overrides of grid axes (algo, her, strength, seed) replace the axis; any other override (e.g.
    ``env.target_radius=0.05``, ``backend=batched``, ``out_root=...``) applies to every run.
    """
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    base = [f"profile={profile}"]
    GlobalHydra.instance().clear()
    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        cfg = compose("config", overrides=base, return_hydra_config=True)
        params = {str(k): str(v) for k, v in cfg.hydra.sweeper.params.items()}
        fixed = []
        for ov in normalize_overrides(overrides or []):
            k, v = ov.split("=", 1)
            if k in params:
                params[k] = v
            else:
                fixed.append(ov)
        jobs = split_jobs([f"{k}={v}" for k, v in params.items()])
        by_condition: dict[tuple[str, ...], Config] = {}
        runs = []
        for job in jobs:
            seed_ov = [o for o in job if o.startswith("seed=")]
            cond = tuple(o for o in job if not o.startswith("seed="))
            if cond not in by_condition:  # one composition per condition: seeds only change `seed`
                by_condition[cond] = to_config(compose("config", overrides=[*base, *cond, *fixed]))
            seed = int(seed_ov[0].split("=", 1)[1]) if seed_ov else by_condition[cond].seed
            c = dataclasses.replace(by_condition[cond], seed=seed)
            runs.append(GridRun.of(c))
    return sorted(runs, key=lambda r: (r.key.algo, r.key.her, r.key.strength, r.key.seed))


@dataclass
class GridStatus:
    """The runs of a grid sorted by state: finished, stale (other code or config), missing, locked (being trained).

    ``bad_done`` are the missing runs whose done.json is there but damaged or foreign, each with the
    one-line message naming the file (:class:`armrepro.runs.done_record.BadDoneFile`): the stages
    skip them as bad inputs under ``--allow-bad-inputs``, as missing runs under ``--allow-partial``.
    """

    finished: list[GridRun]
    stale: list[tuple[GridRun, str]]
    missing: list[tuple[GridRun, str]]
    locked: list[tuple[GridRun, str]] = field(default_factory=list)
    bad_done: list[tuple[GridRun, str]] = field(default_factory=list)


def split_finished(runs: list[GridRun]) -> GridStatus:
    """Sort ``runs`` by the state of their directories (``done.json`` against config and code; a live lock first).

    A done.json that is damaged or not what training writes (``armrepro.runs.done_record``) makes its
    run missing, with the file and what is wrong as the reason.
    """
    st = GridStatus([], [], [])
    for r in runs:
        held = lock.holder(r.run_dir)
        if held is not None:
            st.locked.append((r, lock.held_reason(held)))
            continue
        path = r.run_dir / layout.DONE_FILE
        if not path.exists():
            st.missing.append((r, "not started" if not r.run_dir.exists() else "unfinished"))
            continue
        try:
            done = read_done(path)
        except BadDoneFile as err:  # damaged or foreign: counted with the unfinished runs, the file named
            st.missing.append((r, f"bad done.json: {err}"))
            st.bad_done.append((r, str(err)))
            continue
        except OSError as err:
            st.missing.append((r, f"unreadable done.json ({err})"))
            st.bad_done.append((r, f"{path}: unreadable ({type(err).__name__}: {err.strerror or err})"))
            continue
        why = stale_reason(done, r.config_hash)
        if why is None:
            st.finished.append(r)
        else:
            st.stale.append((r, why))
    return st
