"""The config hash and run directory of every published kind of run, recorded before a refactor.

``python tests/config_hashes.py record`` writes ``tests/data/config_hashes.json``: for each profile,
backend and reading (one seed per condition and strength: a seed changes only ``seed``), the
config hash and run directory of the grid's runs. A refactor that changes a hash makes every
published run of that kind stale, so ``tests/test_config_hashes.py`` compares against the record.
Re-record it only for a deliberate change of results, and say so in the commit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

RECORD = Path(__file__).parent / "data" / "config_hashes.json"
PROFILES = ("smoke", "paper")  # the golden record's and the published studies' (quick runs are never published)
BACKENDS = ("batched", "sb3")
#: the readings of the published studies (and the paper-literal pair), one study each
READINGS = ("baseline", "shared-hparams", "action-noise", "reward-replace", "reward-entry", "relabel-penalty",
            "euler-single-step", "activation-15-50", "activation-50-66", "das3-hill", "joint-damping",
            "soft-joint-limits", "clamp-stops", "eval-from-training", "[euler-single-step,reward-entry]",
            "[activation-50-66,reward-entry]")


def collect() -> dict[str, dict[str, list[str]]]:
    """{"profile/backend/reading": {"algo/her/strength": [config hash, run dir]}} of seed 0."""
    from armrepro.study.expand import expand_grid

    out: dict[str, dict[str, list[str]]] = {}
    for profile in PROFILES:
        for backend in BACKENDS:
            for reading in READINGS:
                runs = expand_grid(profile, ["seed=0", f"backend={backend}", f"reading={reading}"])
                out[f"{profile}/{backend}/{reading}"] = {
                    f"{r.key.algo}/{r.key.her}/{r.key.strength}": [r.config_hash, r.run_dir.as_posix()]
                    for r in runs}
    return out


if __name__ == "__main__" and sys.argv[1:] == ["record"]:
    RECORD.write_text(json.dumps(collect(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {RECORD}")
