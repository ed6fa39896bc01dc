"""Code fingerprints proven to train the same results: a refactor of the training path without a retrain.

A finished run is stale when the code that trained it is not the current code: its code fingerprint
(:func:`armrepro.runs.identity.code_fingerprint`, a digest of the training path's source) differs. A
refactor that moves fingerprinted source but no number would then make every published run stale.
:data:`EQUIVALENT` records such a refactor: the new fingerprint, the one it equals, the commit, and the
evidence, which is always both of

* ``tests/test_golden.py`` passing unchanged (the smoke grid of both backends, curves and weights bit for
  bit) and ``tests/test_config_hashes.py`` (every published kind of run keeps its config hash), and
* one published seed of every condition retrained on the published profile to the same learning curve
  (``python -m armrepro.publish.reproduce``, which prints the row to add here).

The stale checks (:func:`armrepro.runs.identity.stale_reason`) and ``publish`` compare fingerprints with
:func:`same_code`. A row is added by hand, with the evidence, in the commit that changes the fingerprint;
it is never computed. This module is not part of the fingerprint, so adding a row changes no run.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Equivalence:
    """Fingerprint ``new`` trains what ``old`` trained, shown by ``evidence`` at ``commit``."""

    new: str
    old: str
    commit: str  # the commit whose source has fingerprint ``new``
    evidence: str  # the commands run and what they showed (machine, date)


#: Every proven equivalence, oldest first.
EQUIVALENT: tuple[Equivalence, ...] = (
    # issue 35: one home per value, done.json typed, algorithms through the registry (SAC), the config
    # package, the storage package; DDPG and TD3 train what they trained
    Equivalence(new="729f8a4b1f7f2de7", old="ea1ef328e1bc66b5", commit="0a9b5e2",
                evidence="python -m armrepro.publish.reproduce --seed 0: 8/8 seeds equal their published curves "
                         "at all 8 checkpoints (AMD EPYC, 2 cores, Linux 7.3, 2026-12-25); tests/test_golden.py "
                         "and tests/test_config_hashes.py pass unchanged"),
)


def equivalence_class(fingerprint: str, table: tuple[Equivalence, ...] | None = None) -> frozenset[str]:
    """Every fingerprint proven to train what ``fingerprint`` trains (itself included; the relation is
    symmetric and transitive over ``table``, default :data:`EQUIVALENT`)."""
    rows = EQUIVALENT if table is None else table
    found, todo = {fingerprint}, [fingerprint]
    while todo:
        f = todo.pop()
        for r in rows:
            for a, b in ((r.new, r.old), (r.old, r.new)):
                if a == f and b not in found:
                    found.add(b)
                    todo.append(b)
    return frozenset(found)


def same_code(a: object, b: object, table: tuple[Equivalence, ...] | None = None) -> bool:
    """Whether fingerprints ``a`` and ``b`` train the same results: equal, or proven equivalent. A missing
    fingerprint (None, not a string) is never the same code."""
    if not isinstance(a, str) or not isinstance(b, str) or not a or not b:
        return False
    return a == b or b in equivalence_class(a, table)


__all__ = ["EQUIVALENT", "Equivalence", "equivalence_class", "same_code"]
