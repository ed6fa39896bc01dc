"""The paper-literal factorial: the interaction estimate, the restore verdict, the cells found in an index."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from helpers import make_outputs

from armrepro.report import effects as E
from armrepro.report import factorial as F
from armrepro.report.inputs import load


def _inp(spec: dict[tuple[str, float], list[float]]) -> object:
    """A study holding only eval_runs: {(condition, strength): final success of seeds 0, 1, ...}."""
    rows = [{"condition": c, "strength": s, "seed": k, "fraction_success": f, "trained": f > 0,
             "ttt_median": 0.3 if f > 0 else math.nan}
            for (c, s), fs in spec.items() for k, f in enumerate(fs)]

    class Inp:
        eval_runs = pd.DataFrame(rows)
    return Inp()


def test_did_is_the_mean_difference_in_differences_over_seeds() -> None:
    base, a, b, ab = np.array([1.0, 1.0]), np.array([0.0, 0.2]), np.array([1.0, 0.8]), np.array([1.0, 1.0])
    est, lo, hi, p = F.did(base, a, b, ab)
    # seed 0: (1 - 0) - (1 - 1) = 1; seed 1: (1 - 0.2) - (0.8 - 1) = 1.0 -> mean 1.0
    assert est == 1.0 and lo == hi == 1.0 and p < 0.01
    assert all(math.isnan(x) for x in F.did(*(np.array([]),) * 4))


def test_the_pair_restores_what_the_euler_step_breaks() -> None:
    n = 16
    base = _inp({("DDPG-HER", 1.0): [0.95] * n})
    euler = _inp({("DDPG-HER", 1.0): [0.05] * n})
    entry = _inp({("DDPG-HER", 1.0): [0.95] * n})
    both = _inp({("DDPG-HER", 1.0): [0.94] * n})
    (x,) = F.interactions([base, euler, entry, both])
    assert x.n_seeds == n and x.trained == ("16/16",) * 4
    assert x.euler_vs_base[0] < 0 and x.both_vs_euler[0] > 0 and x.both_vs_base[0] < 0
    assert F.restore_verdict(x, x.euler_vs_base[1], x.both_vs_euler[1], x.both_vs_base[1]) == F.PARTLY
    assert F.restore_verdict(x, x.euler_vs_base[1], x.both_vs_euler[1], 1.0) == F.RESTORES
    assert F.restore_verdict(x, x.euler_vs_base[1], 1.0, 1.0) == F.NOT_RESTORED
    assert F.restore_verdict(x, 1.0, 0.0, 0.0) == F.NOT_BROKEN
    # the interaction of final success: (0.94 - 0.05) - (0.95 - 0.95) = 0.89 on every seed
    assert abs(x.did_success[0] - 0.89) < 1e-12 and x.did_success[3] < 0.01


def test_interactions_pair_only_the_seeds_all_cells_share() -> None:
    base = _inp({("TD3", 1.0): [1.0] * 32})
    euler = _inp({("TD3", 1.0): [1.0] * 8})
    (x,) = F.interactions([base, euler, _inp({("TD3", 1.0): [1.0] * 16}), _inp({("TD3", 1.0): [0.0] * 32})])
    assert x.n_seeds == 8 and x.trained == ("32/32", "8/8", "16/16", "0/32")
    empty = F.interactions([base, _inp({("TD3", 0.5): [1.0]}), base, base])
    assert empty[0].n_seeds == 0 and F.restore_verdict(empty[0], 0.0, 0.0, 0.0) == F.NOT_MEASURED


def test_default_rule_is_stopped_by_a_her_row_moved_away() -> None:
    row = dict(baseline="", reading="", effect=0.1, lo=0.0, hi=0.2, p=0.01, p_holm=0.01, agrees=True)
    toward = E.Effect(row="final success: DDPG, 100 %", kind="final success", move=E.TOWARD, **row)
    away = E.Effect(row="Table I: DDPG-HER, 50 %", kind="Table I", move=E.AWAY, **row)
    away_no_her = E.Effect(row="time to target: TD3-HER, 100 %", kind="time to target", move=E.AWAY, **row)
    assert F.default_rule([toward, away_no_her]) == (True, [])
    assert F.default_rule([toward, away]) == (False, ["Table I: DDPG-HER, 50 %"])
    assert F.default_rule([])[0] is False


def test_cells_found_by_their_readings_the_largest_study_of_each() -> None:
    index = {"studies": [
        {"name": "euler-single-step", "n_runs": 32, "overrides": ["seed=range(0,8)", "reading=[euler-single-step]"]},
        {"name": "combination euler-single-step", "n_runs": 256, "overrides": ["reading=[euler-single-step]"]},
        {"name": "reward-entry", "n_runs": 96, "overrides": ["reading=[reward-entry]"]},
        {"name": "combination euler-single-step+reward-entry", "n_runs": 256,
         "overrides": ["reading=[euler-single-step,reward-entry]"]},
        {"name": "baseline", "n_runs": 96, "overrides": ["strength=0.5,1.0"]}]}
    cells = F.find_cells(index)
    assert cells[frozenset([F.EULER])]["name"] == "combination euler-single-step"
    assert cells[frozenset(F.FACTORS)]["n_runs"] == 256 and len(cells) == 3


def test_section_on_a_synthetic_study_in_every_cell(tmp_path: Path) -> None:
    inp = load(make_outputs(tmp_path))
    index = {"studies": [{"name": n, "n_runs": 1, "overrides": [f"reading=[{r}]"]}
                         for n, r in [("e", F.EULER), ("r", F.ENTRY), ("b", f"{F.EULER},{F.ENTRY}")]]}
    lines = F.section(inp, index, lambda path: inp, lambda st, ix: Path(st["name"]))
    text = "\n".join(lines)
    assert "Does the pair restore DDPG-HER" in text and F.NOT_BROKEN in text  # four equal cells: nothing broken
    assert "Table I, trained k/n" in text and "| cell " in text
    assert F.section(inp, {"studies": []}, load, None)[-2].startswith("Not trained")
