"""A study's sweep expanded once into its plan: profile x grid x overrides -> every run, with its job and cost.

:func:`build_plan` is the one expansion. The jobs are those Hydra's basic sweeper launches for
``python -m armrepro -m profile=<profile> <overrides>`` (:func:`armrepro.study.sweep.split_jobs` over the
grid of ``conf/sweep/grid.yaml``, the profile's strengths (``conf/sweep/strengths/``) and the overrides,
numbered as Hydra numbers them); each job's config is composed once per condition (seeds only change
``seed``), and each run gets its directory and variant from ``armrepro.runs.identity``, the job that
trains it from ``armrepro.runs.jobs`` and its cost from ``armrepro.runs.schedule``. Overrides of grid axes
(algo, her, strength, seed) replace the axis; any other override (``env.target_radius=0.05``,
``backend=batched``, ``out_root=...``) applies to every run.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence
from pathlib import Path

from armrepro.config import NON_RESULT_KEYS, Config
from armrepro.study.spec import RunSpec, StudyPlan

#: Keys that say where a study lives, not which runs it has: the plan records them in fields of their own.
PLACE_KEYS = ("profile", "backend", "out_root")
#: Sources (under src/armrepro) that decide a plan's content besides conf/: what :func:`plan_inputs` digests.
PLAN_SOURCES = ("config", "algorithms.py", "runs/identity.py", "runs/layout.py", "runs/jobs.py",
                "runs/schedule.py", "runs/driver.py", "study/sweep.py", "study/spec.py", "study/expand.py")


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def study_overrides(overrides: Sequence[str]) -> tuple[str, ...]:
    """The overrides that make a study's runs what they are: ``overrides`` normalized, without the keys of
    :data:`PLACE_KEYS`, those that change no result (``keep_stale``, ``progress_bar``) and Hydra's own."""
    from armrepro.config import normalize_overrides

    drop = set(PLACE_KEYS) | set(NON_RESULT_KEYS)
    return tuple(o for o in normalize_overrides(list(overrides)) if _key(o) not in drop
                 and not _key(o).startswith("hydra"))


def plan_inputs() -> str:
    """Digest of what a plan is computed from besides its overrides: conf/ and :data:`PLAN_SOURCES`.

    A plan whose digest differs from this code's is out of date (``armrepro.study.store``).
    """
    import importlib.resources

    from armrepro.config import CONFIG_MODULE

    h = hashlib.sha256()
    conf = Path(str(importlib.resources.files(CONFIG_MODULE)))
    for f in sorted(conf.rglob("*.yaml"), key=lambda p: p.relative_to(conf).as_posix()):
        h.update(b"conf/" + f.relative_to(conf).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    from armrepro.runs.identity import source_files

    src = Path(__file__).resolve().parents[1]
    for f in source_files(src, PLAN_SOURCES):
        h.update(f.relative_to(src).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def build_plan(profile: str | None, overrides: Sequence[str] = ()) -> StudyPlan:
    """The plan of ``python -m armrepro -m profile=<profile> <overrides>``: every run of its grid, sorted
    (``profile`` None: the overrides' own, or the default profile).

    ValueError when the sweep spans several backends, out_roots or profiles (a plan is of one study);
    a config training would reject raises ``armrepro.config.ConfigError``.
    """
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    from armrepro.config import CONFIG_MODULE, CONFIG_NAME, VERSION_BASE, normalize_overrides, to_config
    from armrepro.runs.identity import code_fingerprint
    from armrepro.runs.jobs import configs_to_train
    from armrepro.study.sweep import split_jobs

    named = [f"profile={profile}"] if profile is not None else []
    ovs = normalize_overrides([*named, *[o for o in overrides if profile is None or _key(o) != "profile"]])
    parsed = OverridesParser.create().parse_overrides(ovs)
    fixed = [o.input_line for o in parsed if not o.is_sweep_override()]
    GlobalHydra.instance().clear()
    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        cfg = compose(CONFIG_NAME, overrides=fixed, return_hydra_config=True)
        params = OmegaConf.to_container(cfg.hydra.sweeper.params, resolve=True) or {}
        jobs = split_jobs([f"{k}={v}" for k, v in params.items()] + ovs)  # type: ignore[union-attr]
        by_condition: dict[tuple[str, ...], Config] = {}
        grid: list[tuple[int, tuple[str, ...], Config]] = []
        trained_by: dict[tuple[tuple[str, ...], int], int] = {}
        for num, job in enumerate(jobs):
            job = [o for o in job if not _key(o).startswith("hydra")]
            cond = tuple(o for o in job if _key(o) != "seed")
            if cond not in by_condition:  # one composition per condition: seeds only change `seed`
                by_condition[cond] = to_config(compose(CONFIG_NAME, overrides=list(cond)))
            seeds = [o.split("=", 1)[1] for o in job if _key(o) == "seed"]
            c = dataclasses.replace(by_condition[cond], seed=int(seeds[0]) if seeds else by_condition[cond].seed)
            grid.append((num, cond, c))
            for x in configs_to_train(c, multirun=True):  # batched: the seed-0 job trains the condition's seeds
                trained_by.setdefault((cond, int(x.seed)), num)
        # inside the Hydra context: naming the variants composes the defaults with it (identity.variant_of)
        runs = sorted((RunSpec.of(c, trained_by.get((cond, int(c.seed)))) for _, cond, c in grid),
                      key=lambda r: (r.key.algo, r.key.her, r.key.strength, r.key.seed))
    places = {(str(r.config.profile.name), str(r.config.backend), str(r.config.out_root)) for r in runs}
    if len(places) != 1:
        raise ValueError(f"a plan is of one profile, backend and out_root; this sweep spans {sorted(places)}")
    (name, backend, out_root), = places
    return StudyPlan(name, backend, out_root, study_overrides(overrides), study_variant(runs),
                     code_fingerprint()["id"], plan_inputs(), tuple(runs))


def expand_grid(profile: str, overrides: Sequence[str] = ()) -> list[RunSpec]:
    """Every run of ``profile``'s sweep with ``overrides`` (:func:`build_plan`'s runs), sorted."""
    return list(build_plan(profile, overrides).runs)


def study_variant(runs: Sequence[RunSpec]) -> str | None:
    """The variant name shared by the runs of a study (None: the profile's defaults)."""
    from armrepro.runs.identity import variant_name, variant_of

    variants = [variant_of(r.config) for r in runs]
    requested = sorted({name for r in runs for name, on in r.config.readings.items() if on} - {"baseline"})
    if requested and all(v.name is None or v.readings and not v.extra for v in variants):
        # a readings study: its runs live under the readings that change them (or are the baseline's)
        return "reading=" + "+".join(requested)
    names = sorted({v.name or "" for v in variants})
    if names == [""]:
        return None
    if len(names) == 1:
        return names[0]
    return variant_name({"variants": names})


__all__ = ["PLACE_KEYS", "PLAN_SOURCES", "build_plan", "expand_grid", "plan_inputs", "study_overrides",
           "study_variant"]
