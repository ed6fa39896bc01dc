"""Which runs of a study's plan are finished with the current config and code, stale, missing or locked.

The runs are the plan's (:class:`armrepro.study.spec.RunSpec`, from ``plan.json``: the one expansion of
the study's sweep, :mod:`armrepro.study.expand`), so a stage reports on exactly the runs the study
trains, in the directories the run driver puts them in (backend and variant included).
A finished run whose config hash or code fingerprint differs from what the current code gives is
*stale*: stages refuse it unless told to accept it. A run whose directory is locked
(``armrepro.runs.lock``: a process is training it now) is *locked*: no stage reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from armrepro.runs import layout, lock
from armrepro.runs.done_record import BadDoneFile, read_done
from armrepro.runs.identity import stale_reason
from armrepro.study.spec import RunSpec


@dataclass
class GridStatus:
    """The runs of a grid sorted by state: finished, stale (other code or config), missing, locked (being trained).

    ``bad_done`` are the missing runs whose done.json is there but damaged or foreign, each with the
    one-line message naming the file (:class:`armrepro.runs.done_record.BadDoneFile`): the stages
    skip them as bad inputs under ``--allow-bad-inputs``, as missing runs under ``--allow-partial``.
    """

    finished: list[RunSpec]
    stale: list[tuple[RunSpec, str]]
    missing: list[tuple[RunSpec, str]]
    locked: list[tuple[RunSpec, str]] = field(default_factory=list)
    bad_done: list[tuple[RunSpec, str]] = field(default_factory=list)


def split_finished(runs: list[RunSpec]) -> GridStatus:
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
