"""One readings study's published tables from several stage runs at disjoint muscle strengths, joined row by row.

The sensitivity stage may train a reading in several stage runs of the same code: 100 % force in one, 50 %
in a later one, 16 seeds at 100 % in a third. Every table a study publishes (``eval/``, ``shrink_target/``,
``robustness/``, ``coactivation/``, ``behaviour/``) has a ``strength`` column, and each of its rows belongs to
one strength, so a study is the row-wise union of its stage runs' tables (its *parts*), each part at strengths
of its own. :func:`kept_parts` decides, for a later stage run's study and each published part: it supersedes
the part when it covers the part's seeds and strengths (the part's rows go), it stands beside it when it is the
same reading at other strengths (the rows stay), and anything else would drop published runs (an error). In
``meta.json`` the parts' counts add up and lists are concatenated; each part's own meta is kept under ``parts``.
"""

from __future__ import annotations

import gzip
import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from armrepro.publish.tables import write_published

# meta.json numbers that count runs, steps or seconds: they add up when two stage runs' tables are joined
COUNT_KEYS = frozenset({"n_runs", "evaluated_runs", "finished_runs", "expected_runs", "n_time_steps",
                        "n_time_steps_movement", "n_bad_inputs", "stage_wall_s"})


def budget(overrides: Sequence[str] | None) -> tuple[int | None, frozenset[float] | None, tuple[str, ...]]:
    """(seeds, strengths, the other overrides) of a study's overrides; None = the profile's every seed / strength."""
    seeds: int | None = None
    strengths: frozenset[float] | None = None
    rest = []
    for o in overrides or ():
        if o.startswith("seed=range(0,") and o.endswith(")"):
            seeds = int(o[len("seed=range(0,"):-1])
        elif o.startswith("strength="):
            strengths = frozenset(round(float(x), 6) for x in o.split("=", 1)[1].split(","))
        else:
            rest.append(o)
    return seeds, strengths, tuple(rest)


def parts(entry: dict[str, Any]) -> list[dict[str, Any]]:
    """The stage runs an index entry is made of (``overrides`` and ``n_runs`` of each): itself unless joined."""
    return list(entry.get("parts") or [{"overrides": list(entry.get("overrides") or []), "n_runs": entry.get("n_runs")}])


def _covers(new: Sequence[str] | None, old: Sequence[str] | None) -> bool:
    """Whether a study of overrides ``new`` holds every run of one of ``old`` (seeds and strengths; None = all)."""
    o_seeds, o_str, _ = budget(old)
    n_seeds, n_str, _ = budget(new)
    return ((n_seeds is None or (o_seeds is not None and n_seeds >= o_seeds))
            and (n_str is None or (o_str is not None and o_str <= n_str)))


def kept_parts(old: dict[str, Any], new: dict[str, Any]) -> list[bool]:
    """For each part of the published ``old``: kept beside the later ``new`` (True) or superseded by it (False).

    A part is superseded when ``new`` covers its seeds and strengths, kept when it is the same reading at
    other strengths; ValueError when neither (merging would drop published runs).
    """
    n_seeds, n_str, n_rest = budget(new.get("overrides"))
    out = []
    for part in parts(old):
        if _covers(new.get("overrides"), part["overrides"]):
            out.append(False)
            continue
        _, p_str, p_rest = budget(part["overrides"])
        if (p_str is not None and n_str is not None and not p_str & n_str and p_rest == n_rest
                and old.get("name") == new.get("name")):
            out.append(True)
            continue
        raise ValueError(
            f"study {new.get('name')!r} ({', '.join(new.get('overrides') or ['whole grid'])}) neither covers the "
            f"published {old.get('name')!r} ({', '.join(part['overrides'] or ['whole grid'])}) nor adds other "
            "strengths of the same reading: merging would drop published runs. Give the stage run the published "
            "budget as well, or other strengths only")
    return out


def join_entries(old: dict[str, Any], new: dict[str, Any], keep: Sequence[bool]) -> dict[str, Any]:
    """The index entry of a joined study: ``new``'s, with the parts of ``old`` that ``keep`` keeps
    (:func:`kept_parts`) and ``new`` as its parts.

    Its ``overrides`` give the union of the parts' strengths, and their seeds when all parts have the same.
    """
    ps = [p for p, k in zip(parts(old), keep) if k] + parts(new)
    budgets = [budget(p["overrides"]) for p in ps]
    strengths = sorted(set().union(*(b[1] or () for b in budgets)))
    seeds = {b[0] for b in budgets}
    overrides = [*([f"seed=range(0,{seeds.pop()})"] if len(seeds) == 1 and None not in seeds else []),
                 "strength=" + ",".join(repr(float(s)) for s in strengths), *budgets[-1][2]]
    return {**new, "overrides": overrides, "n_runs": sum(int(p.get("n_runs") or 0) for p in ps), "parts": ps}


def join_meta(a: dict[str, Any], b: dict[str, Any], overrides: Sequence[str] | None = None) -> dict[str, Any]:
    """Two stage runs' meta.json of one table directory as one: counts added, lists concatenated, flags or-ed.

    A key whose values differ otherwise (a commit, a version) keeps ``b``'s value; both are listed under
    ``joined_values``. ``overrides`` (the joined study's) replaces both runs' ``overrides``.
    """
    out: dict[str, Any] = {}
    differ: dict[str, list[Any]] = {}
    for key in [*a, *(k for k in b if k not in a)]:
        if key in ("joined_values", "parts"):
            continue
        if key not in a or key not in b:
            out[key] = b.get(key, a.get(key))
        elif key == "overrides" and overrides is not None:
            out[key] = list(overrides)
        elif (key in COUNT_KEYS and isinstance(a[key], (int, float)) and isinstance(b[key], (int, float))
              and not isinstance(a[key], bool)):
            total = a[key] + b[key]
            out[key] = round(total, 6) if isinstance(total, float) else total
        elif a[key] == b[key]:
            out[key] = b[key]
        elif isinstance(a[key], bool) and isinstance(b[key], bool):
            out[key] = a[key] or b[key]
        elif isinstance(a[key], list) and isinstance(b[key], list):
            out[key] = a[key] + b[key]
        else:
            out[key] = b[key]
            differ[key] = [a[key], b[key]]
    earlier = {k: v for k, v in (a.get("joined_values") or {}).items()}
    for k, v in differ.items():
        earlier[k] = [*earlier.get(k, [v[0]]), v[1]]
    if earlier:
        out["joined_values"] = earlier
    return out


def _read_text(path: Path) -> str:
    return gzip.decompress(path.read_bytes()).decode() if path.name.endswith(".gz") else path.read_text()


def _csv_text(a: str, b: str, drop: frozenset[float]) -> str:
    """Two CSV texts as one: ``a``'s rows but those at strengths ``drop``, then ``b``'s (the union of their
    columns); cells are kept as written."""
    import io

    import pandas as pd

    def read(text: str) -> pd.DataFrame:
        return pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False, na_filter=False)

    old = read(a)
    new = read(b) if b.strip() else old.iloc[:0]
    if drop and "strength" in old.columns:
        old = old[~old["strength"].map(lambda x: round(float(x), 6) in drop)]
    both = pd.concat([old, new], ignore_index=True, sort=False).fillna("")
    return both.to_csv(index=False)


def _tables(d: Path) -> dict[str, Path]:
    """The CSV and JSON files below ``d`` by their path relative to it, ``.csv.gz`` named as its ``.csv``."""
    out = {}
    for f in sorted(d.rglob("*")) if d.is_dir() else []:
        if f.is_file() and (f.suffix == ".json" or f.name.endswith((".csv", ".csv.gz"))):
            out[f.relative_to(d).as_posix().removesuffix(".gz")] = f
    return out


def joined_meta(old: dict[str, Any] | None, keep: Sequence[bool], new: dict[str, Any] | None,
                overrides: Sequence[str] | None) -> dict[str, Any] | None:
    """A joined table directory's meta.json: the kept parts' metas of ``old`` and ``new``'s folded by
    :func:`join_meta`, each part's own meta listed under ``parts``."""
    old_parts = list((old or {}).get("parts") or ([old] if old is not None else []))
    if old is not None and len(old_parts) != len(keep):
        raise ValueError(f"a published meta.json holds {len(old_parts)} parts, its study {len(keep)}")
    ps = [p for p, k in zip(old_parts, keep) if k] + ([new] if new is not None else [])
    if not ps:
        return None
    out = ps[0]
    for p in ps[1:]:
        out = join_meta(out, p, overrides)
    return {**out, "parts": ps} if len(ps) > 1 else out


def join_tables(old: Path, new: Path, out: Path, overrides: Sequence[str] | None, keep: Sequence[bool],
                drop: frozenset[float], gzip_above: int, max_bytes: int) -> list[str]:
    """Write into ``out`` the tables of study directories ``old`` and ``new`` joined (``out`` may be ``new``).

    ``keep`` tells which of ``old``'s parts stay (:func:`kept_parts`) and ``drop`` the strengths ``new``
    supersedes: CSV rows of ``old`` at those strengths are left out, ``new``'s follow ``old``'s; a CSV above
    ``gzip_above`` bytes is written gzipped as the publish step writes it; ``meta.json`` files are joined by
    :func:`joined_meta`. Returns the tables left out (above ``max_bytes`` even gzipped).
    """
    a, b = _tables(old), _tables(new)
    texts: dict[str, str] = {}
    for rel in [*a, *(r for r in b if r not in a)]:
        if rel.endswith(".json"):
            ja = json.loads(a[rel].read_text()) if rel in a else None
            jb = json.loads(b[rel].read_text()) if rel in b else None
            joined = joined_meta(ja, keep, jb, overrides) if ja is not None else jb
            if joined is not None:
                texts[rel] = json.dumps(joined, indent=2, sort_keys=True) + "\n"
        elif rel in b:
            texts[rel] = _csv_text(_read_text(a[rel]), _read_text(b[rel]), drop) if rel in a else _read_text(b[rel])
        else:
            texts[rel] = _csv_text(_read_text(a[rel]), "", drop) if drop else _read_text(a[rel])
    tmp = out.with_name(out.name + ".joining")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    left = []
    for rel, text in texts.items():
        why = write_published(tmp / rel, text.encode(), gzip_above, max_bytes)
        if why:
            left.append(f"{rel} ({why})")
    shutil.rmtree(out, ignore_errors=True)
    tmp.rename(out)
    return left


__all__ = ["budget", "join_entries", "join_meta", "join_tables", "joined_meta", "kept_parts", "parts"]
