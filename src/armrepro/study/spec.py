"""The study plan as one typed record: every run a study's sweep asks for, and the study they make up.

A :class:`RunSpec` is one run: its grid coordinates, the config it is trained with, that config's hash,
its variant and directory (``armrepro.runs.identity``), the sweep job that trains it and its estimated
cost. A :class:`StudyPlan` is a study's runs with what it was made from (profile, backend, out_root, the
overrides) and the digest of the inputs that decide them (:attr:`StudyPlan.inputs`).

``plan.json`` is this record as JSON: :meth:`StudyPlan.to_json` is its one writer and
:meth:`StudyPlan.from_json` its one reader (schema :data:`SCHEMA`). A plan is built by
:func:`armrepro.study.expand.build_plan` and kept on disk by :mod:`armrepro.study.store`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from armrepro.config import Config
from armrepro.runs.layout import RunKey

#: Version of the JSON form; a reader refuses any other.
SCHEMA = 1
#: The ``kind`` field of every plan.json (a JSON file of another kind is refused by it).
KIND = "armrepro-study-plan"


class PlanError(ValueError):
    """A plan that cannot be read, or is not the plan asked for; the message is one line."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: the config it is trained with, its identity, the job that trains it and its cost."""

    key: RunKey
    config: Config
    config_hash: str
    run_dir: Path
    variant: str | None  # the run's own variant directory (None: the profile's defaults)
    job: int | None  # number of the sweep job that trains it (batched: its condition's seed-0 job); None: none
    cost: float  # estimated matmul FLOP of training it (armrepro.runs.schedule.training_cost)

    @staticmethod
    def of(c: Config, job: int | None = None) -> "RunSpec":
        """The run config ``c`` describes (directory and variant from ``armrepro.runs.identity``)."""
        from armrepro.runs.identity import config_hash, run_dir_of, run_key, variant_of
        from armrepro.runs.schedule import training_cost

        return RunSpec(run_key(c), c, config_hash(c), run_dir_of(c), variant_of(c).name, job, training_cost(c))


@dataclass(frozen=True)
class StudyPlan:
    """Every run of one study, sorted by (algo, her, strength, seed), and what the study was made from."""

    profile: str
    backend: str
    out_root: str  # the runs' out_root (config key), as the configs hold it
    overrides: tuple[str, ...]  # the study's overrides (armrepro.study.expand.study_overrides)
    variant: str | None  # the study's variant: where its tables live (None: the profile's defaults)
    code_fingerprint: str  # the code the runs are trained by (armrepro.runs.identity.code_fingerprint)
    inputs: str  # digest of conf/ and the code that expands a sweep (armrepro.study.expand.plan_inputs)
    runs: tuple[RunSpec, ...]

    def find(self, algo: str, her: bool, strength: float, seed: int) -> RunSpec | None:
        """The run with these grid coordinates (a table row's), or None when the plan has none."""
        return self._by_key.get(RunKey(str(algo), bool(her), float(strength), int(seed)))

    @functools.cached_property
    def _by_key(self) -> dict[RunKey, RunSpec]:
        return {r.key: r for r in self.runs}

    # --- JSON: the one writer and the one reader ------------------------------------------------
    def to_json(self) -> str:
        """The plan as JSON text: each distinct condition's config once, each run by its coordinates."""
        from armrepro.runs.identity import config_dict

        conditions: list[dict[str, Any]] = []
        seen: dict[str, int] = {}
        runs = []
        for r in self.runs:
            cond = config_dict(dataclasses.replace(r.config, seed=0))
            text = json.dumps(cond, sort_keys=True)
            if text not in seen:
                seen[text] = len(conditions)
                conditions.append(cond)
            runs.append({"algo": r.key.algo, "her": r.key.her, "strength": r.key.strength, "seed": r.key.seed,
                         "condition": seen[text], "config_hash": r.config_hash, "variant": r.variant,
                         "run_dir": r.run_dir.relative_to(Path(self.out_root)).as_posix(), "job": r.job,
                         "cost": r.cost})
        doc = {"kind": KIND, "schema": SCHEMA, "profile": self.profile, "backend": self.backend,
               "out_root": self.out_root, "overrides": list(self.overrides), "variant": self.variant,
               "code_fingerprint": self.code_fingerprint, "inputs": self.inputs, "conditions": conditions,
               "runs": runs}
        return json.dumps(doc, indent=1) + "\n"

    @staticmethod
    def from_json(text: str, out_root: str | None = None) -> "StudyPlan":
        """The plan in JSON ``text``; PlanError (one line) when it is not a whole plan of :data:`SCHEMA`.

        Each condition's config is validated as a run's config.yaml is, and every run's config hash is
        checked against the config it names. ``out_root``: where the runs are now (a plan describes the
        runs beside it: a runs tree copied elsewhere keeps its plan; ``out_root`` changes no config hash);
        default the out_root the plan was written for.
        """
        try:
            doc = json.loads(text)
        except ValueError as err:
            raise PlanError(f"not JSON ({err})") from None
        if not isinstance(doc, dict) or doc.get("kind") != KIND:
            raise PlanError(f"not a study plan (no \"kind\": \"{KIND}\")")
        if doc.get("schema") != SCHEMA:
            raise PlanError(f"schema {doc.get('schema')!r}, this code reads schema {SCHEMA}")
        out_root = _get(doc, "out_root", str) if out_root is None else str(out_root)
        conditions = [dataclasses.replace(_config(c, i), out_root=out_root)
                      for i, c in enumerate(_get(doc, "conditions", list))]
        runs = tuple(_run(r, i, conditions, out_root) for i, r in enumerate(_get(doc, "runs", list)))
        overrides = _get(doc, "overrides", list)
        if not all(isinstance(o, str) for o in overrides):
            raise PlanError("\"overrides\" must be a list of strings")
        return StudyPlan(_get(doc, "profile", str), _get(doc, "backend", str), out_root, tuple(overrides),
                         _get(doc, "variant", (str, type(None))), _get(doc, "code_fingerprint", str),
                         _get(doc, "inputs", str), runs)


def _get(d: Any, name: str, kind: type | tuple[type, ...], where: str = "") -> Any:
    """``d[name]`` when it is of ``kind``; PlanError naming the field otherwise."""
    if not isinstance(d, dict) or name not in d:
        raise PlanError(f"{where}lacks \"{name}\"")
    v = d[name]
    if not isinstance(v, kind) or (isinstance(v, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,))):
        raise PlanError(f"{where}\"{name}\" is {type(v).__name__}, not {getattr(kind, '__name__', kind)}")
    return v


def _config(d: Any, i: int) -> Config:
    """Condition ``i``'s config, merged onto the schema and validated (as ``runs.config_file`` reads a run's)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from armrepro.config import ConfigError, validate

    if not isinstance(d, dict):
        raise PlanError(f"condition {i} is not a config mapping")
    try:
        return validate(OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(Config), d)))  # type: ignore[arg-type]
    except (OmegaConfBaseException, ConfigError, ValueError, TypeError) as err:
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise PlanError(f"condition {i} is not a config training accepts ({first[:200]})") from None


def _run(d: Any, i: int, conditions: list[Config], out_root: str) -> RunSpec:
    """Run ``i`` of the JSON form: its condition's config at its seed, its hash checked."""
    from armrepro.runs.identity import config_hash

    where = f"run {i}: "
    cond = _get(d, "condition", int, where)
    if not 0 <= cond < len(conditions):
        raise PlanError(f"{where}condition {cond} is not one of the plan's {len(conditions)}")
    key = RunKey(_get(d, "algo", str, where), _get(d, "her", bool, where),
                 float(_get(d, "strength", (int, float), where)), _get(d, "seed", int, where))
    c = dataclasses.replace(conditions[cond], seed=key.seed)
    chash = _get(d, "config_hash", str, where)
    if (str(c.algo.name), bool(c.her.enabled), float(c.strength)) != (key.algo, key.her, key.strength):
        raise PlanError(f"{where}{key.relpath} is not a run of its condition {cond}")
    if config_hash(c) != chash:
        raise PlanError(f"{where}{key.relpath}: its config has hash {config_hash(c)}, the plan says {chash} "
                        "(written by other code, or edited)")
    job = _get(d, "job", (int, type(None)), where)
    cost = float(_get(d, "cost", (int, float), where))
    rel = _get(d, "run_dir", str, where)
    if Path(rel).is_absolute() or ".." in Path(rel).parts or not rel.endswith(key.relpath):
        raise PlanError(f"{where}run_dir {rel!r} is not {key.relpath} under the plan's out_root")
    return RunSpec(key, c, chash, Path(out_root) / rel, _get(d, "variant", (str, type(None)), where), job, cost)


__all__ = ["KIND", "SCHEMA", "PlanError", "RunSpec", "StudyPlan"]
