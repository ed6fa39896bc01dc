"""The conditions (algorithm x HER) and muscle strengths a study holds, read from its own tables.

Every table, figure and claim of the report iterates over what :func:`present` (or :func:`of_study`) finds,
so a condition the study trained is never left out and none is invented. Conditions are ordered as the
algorithm registry (:data:`armrepro.algorithms.ALGORITHMS`) lists their algorithms, without HER before
with HER (for the paper's algorithms: DDPG, DDPG-HER, TD3, TD3-HER, the paper's Table I order); a label the
registry does not know comes last. Strengths are fractions of able-bodied F_max, ascending. No condition or
strength is named here: the paper's own values stay in :mod:`armrepro.report.paper`, keyed by condition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import pandas as pd

from armrepro import algorithms
from armrepro.report.inputs import STRENGTH_DIGITS, missing_runs
from armrepro.runs import layout

#: the tables of a study whose rows name a condition and a strength (attributes of ``ReportInputs``)
STUDY_TABLES: tuple[str, ...] = ("eval_runs", "eval_curves", "shrink_runs", "coact_hist", "coact_extremes",
                                 "coact_nactive")


@dataclass(frozen=True)
class Condition:
    """One condition: its label (as in tables and figures), its registry algorithm ('' if unknown), HER or not."""

    label: str
    algo: str
    her: bool


@dataclass(frozen=True)
class Pair:
    """An algorithm's two conditions, without and with HER (labels, whether or not both were trained)."""

    algo: str  # registry name
    no_her: str  # label without HER: the algorithm's label (e.g. "DDPG")
    her: str  # label with HER (e.g. "DDPG-HER")

    @property
    def label(self) -> str:
        """The algorithm's label in tables (the no-HER condition's)."""
        return self.no_her


@dataclass(frozen=True)
class StudyConditions:
    """The conditions and strengths present in a study's tables, in report order."""

    conditions: tuple[Condition, ...]
    strengths: tuple[float, ...]  # ascending, fractions of F_max

    @property
    def labels(self) -> tuple[str, ...]:
        """Every condition's label, in report order."""
        return tuple(c.label for c in self.conditions)

    @property
    def her(self) -> tuple[str, ...]:
        """Labels of the conditions trained with HER."""
        return tuple(c.label for c in self.conditions if c.her)

    @property
    def no_her(self) -> tuple[str, ...]:
        """Labels of the conditions trained without HER."""
        return tuple(c.label for c in self.conditions if not c.her)

    def is_her(self, label: str) -> bool:
        """Whether condition ``label`` is trained with HER (False for a label not in the study)."""
        return label in self.her

    @property
    def order(self) -> dict[str, int]:
        """{label: position} for sorting rows by condition."""
        return {c: i for i, c in enumerate(self.labels)}

    @property
    def pairs(self) -> tuple[Pair, ...]:
        """Per registry algorithm with a condition in the study: its no-HER and HER labels (registry order)."""
        seen = list(dict.fromkeys(c.algo for c in self.conditions if c.algo))
        return tuple(Pair(a, algorithms.condition_label(a, False), algorithms.condition_label(a, True))
                     for a in seen)

    @property
    def strongest_first(self) -> tuple[float, ...]:
        """The strengths, highest first (the order of the paper's figures: 100 % before 50 %)."""
        return tuple(reversed(self.strengths))


def _known() -> dict[str, tuple[str, bool]]:
    """{label: (algorithm, her)} of every condition the registry can name (read now: tests may add rows)."""
    return {algorithms.condition_label(a, h): (a, h) for a in algorithms.ALGORITHMS for h in (False, True)}


def _rank(c: Condition) -> tuple[int, int, str]:
    names = list(algorithms.ALGORITHMS)
    return (names.index(c.algo) if c.algo in names else len(names), int(c.her), c.label)


def _conditions_of(df: pd.DataFrame, known: dict[str, tuple[str, bool]]) -> dict[str, Condition]:
    """The conditions of one table, by label (from ``condition``, else from ``algo`` and ``her``)."""
    out: dict[str, Condition] = {}
    if "condition" in df.columns:
        cols = [c for c in ("condition", "her") if c in df.columns]
        for row in df[cols].drop_duplicates().to_dict("records"):
            label = str(row["condition"])
            algo, her = known.get(label, ("", bool(row.get("her", False))))
            out.setdefault(label, Condition(label, algo, her))
    elif {"algo", "her"} <= set(df.columns):
        for algo, her in df[["algo", "her"]].drop_duplicates().itertuples(index=False):
            label = algorithms.condition_label(str(algo), bool(her))
            out.setdefault(label, Condition(label, str(algo), bool(her)))
    return out


def present(*frames: pd.DataFrame | None) -> StudyConditions:
    """The conditions and strengths present in any of ``frames`` (tables with ``condition``/``algo``/``her``
    and ``strength`` columns; empty or absent ones add nothing)."""
    known = _known()
    found: dict[str, Condition] = {}
    strengths: set[float] = set()
    for df in frames:
        if df is None or len(df) == 0:
            continue
        for label, c in _conditions_of(df, known).items():
            found.setdefault(label, c)
        if "strength" in df.columns:
            strengths |= {round(float(s), STRENGTH_DIGITS) for s in pd.to_numeric(df["strength"]).dropna()}
    return StudyConditions(tuple(sorted(found.values(), key=_rank)), tuple(sorted(strengths)))


def planned(inp: Any) -> pd.DataFrame:
    """The runs a study's stages list as missing (planned, not evaluated: ``missing_runs`` of their meta.json),
    as ``algo``/``her``/``strength`` rows (those of algorithms the registry knows)."""
    rows = []
    for text in missing_runs(inp) if isinstance(getattr(inp, "meta", None), dict) else []:
        key = layout.parse_user_relpath(text.split(":")[0].strip())
        if key is not None and key.algo in algorithms.ALGORITHMS:
            rows.append({"algo": key.algo, "her": key.her, "strength": key.strength})
    return pd.DataFrame(rows, columns=["algo", "her", "strength"])


def of_study(inp: Any) -> StudyConditions:
    """The conditions and strengths of a study (a ``ReportInputs``): the union over :data:`STUDY_TABLES` and the
    runs its stages list as missing (a condition of the plan whose runs are all missing keeps its rows)."""
    return present(*(getattr(inp, name, None) for name in STUDY_TABLES), planned(inp))


__all__ = ["Condition", "Pair", "STUDY_TABLES", "StudyConditions", "of_study", "present"]
