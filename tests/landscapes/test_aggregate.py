import math

import pytest

from pdts.landscapes.aggregate import aggregate, family_table, mean_se, relative_to_reference
from pdts.landscapes.aggregate import summary_lines


def _record(label, seed, cvar, family="f", budget=10):
    return {"family": family, "mode": "learning", "batch_size": 16, "budget": budget,
            "label": label, "seed": seed,
            "metrics": {"cvar0.9": cvar, "cvar0.5": cvar / 2, "mean": cvar / 4,
                        "picked_ratio": 1.0, "trained_ratio": 1.0, "top10_hit": 0.1,
                        "pcc": None, "ms_per_iteration": 0.1, "evaluations": 160}}


def test_mean_se_by_hand():
    mean, se, n = mean_se([1.0, 2.0, 3.0, None])
    assert (mean, n) == (2.0, 3) and se == pytest.approx(1.0 / math.sqrt(3))
    assert math.isnan(mean_se([4.0])[1]) and mean_se([None])[2] == 0


def test_relative_to_erm_and_summary():
    records = [_record("erm", s, c) for s, c in enumerate([2.0, 2.2, 1.8])]
    records += [_record("pdts", s, c) for s, c in enumerate([1.0, 1.1, 0.9])]
    records += [_record("erm", 0, 1.0, family="g"), _record("pdts", 0, 1.5, family="g")]
    stats = aggregate(records)
    rel, se = relative_to_reference(stats, ("f", "learning", 16, 10, "pdts"))
    assert rel == pytest.approx(-50.0) and se > 0
    assert relative_to_reference(stats, ("f", "learning", 16, 10, "erm")) is None
    assert relative_to_reference(stats, ("g", "learning", 16, 10, "pdts"))[0] == pytest.approx(50)
    (line,) = summary_lines(stats, ["f", "g"], ["erm", "pdts"], mode="learning", batch_size=16,
                            budgets=[10])
    assert "beats ERM on 1/2 families (1 by > 2 s.e.; 0 worse" in line
    assert "mean +0.0% vs ERM" in line and "worst +50.0% (g)" in line
    table = family_table(stats, "f", ["erm", "pdts"], mode="learning", batch_size=16,
                         budgets=[10])
    assert "| 10 | pdts | 1 ± 0.058 | -50.0 ± " in table and table.count("\n") == 3
