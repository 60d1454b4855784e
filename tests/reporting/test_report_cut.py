import math
import warnings
from pathlib import Path

import pytest

import pdts
from pdts.reporting import ReportWarning, load_runs, write_report
from pdts.reporting.aggregate import group_runs, paired_differences
from pdts.reporting.cut import cut_at, span_mean

from synthetic_runs import RETURN_META, eval_record, return_runs, write_run


def _lengthened(root: Path) -> None:
    """erm / pdts x seeds 0-1 evaluated at 0, 100, 200; seed 1 of both lengthened to 300.

    val_cvar0.9 at 100: erm 10, 20; pdts 15, 30. At 200: erm 40, 50; pdts 30, 80.
    """
    tails = {"erm": [(0, 10, 40, None), (0, 20, 50, 90)], "pdts": [(0, 15, 30, None),
                                                                  (0, 30, 80, 20)]}
    for label, per_seed in tails.items():
        for seed, values in enumerate(per_seed):
            evals = [eval_record("val", 100 * i, 2 * v, v) for i, v in enumerate(values)
                     if v is not None]
            train = [{"iteration": 100 * i + 50, "kind": "train", "evaluations": 10 * (i + 1)}
                     for i in range(len(evals))]
            write_run(root, "toy-return", label, seed, meta=RETURN_META, final=evals[-1],
                      evals=evals, train=train, final_per_task=[1.0, 2.0],
                      ood={"values": [1.0], "per_value": [3.0]})


def test_cut_at_takes_the_first_evaluation_at_or_past_the_point(tmp_path):
    _lengthened(tmp_path)
    run = next(r for r in load_runs(tmp_path) if r.label == "pdts" and r.result["seed"] == 1)
    for at, expected in ((200, 200), (150, 200), (0, 0)):
        cut = cut_at(run, at)
        assert cut.result["final"]["iteration"] == cut.result["budget"] == expected
        assert max(r["iteration"] for r in cut.metrics) <= expected
    cut = cut_at(run, 200)
    assert cut.result["final"]["val_cvar0.9"] == 80
    assert cut.result["evaluations"] == 20  # the train record at 150, not the run's end
    for gone in ("ood", "final_per_task", "timing", "selected"):
        assert gone not in cut.result
    assert cut.meta.ood is None and cut_at(run, 301) is None
    assert run.result["final"]["iteration"] == 300  # the loaded run itself is untouched
    for bad in (-1, 1.5, True, "200"):
        with pytest.raises(pdts.InputDataError, match="`at` must be a budget point"):
            cut_at(run, bad)


def test_span_mean_averages_the_evaluations_in_the_span(tmp_path):
    _lengthened(tmp_path)
    run = next(r for r in load_runs(tmp_path) if r.label == "pdts" and r.result["seed"] == 1)
    assert span_mean(run, "val_cvar0.9", 100) == pytest.approx((30 + 80 + 20) / 3)
    assert span_mean(cut_at(run, 200), "val_cvar0.9", 100) == pytest.approx(55.0)
    assert span_mean(run, "val_cvar0.9", 301) is None
    assert span_mean(run, "val_nothing", 0) is None


def test_paired_differences_pair_by_seed_in_the_metric_direction(tmp_path):
    return_runs(tmp_path)  # val_cvar0.9: erm 10, 30; pdts 40, 60. val_mean: erm 100, 200
    by_label = group_runs(load_runs(tmp_path))["toy-return"]

    def final(column):
        return lambda run: run.result["final"][column]

    tail = paired_differences(by_label, final("val_cvar0.9"), True)["pdts"]
    assert tail.seeds == (0, 1) and tail.mean == 30 and tail.se == 0 and tail.ahead == 2
    mean = paired_differences(by_label, final("val_mean"), True)["pdts"]
    assert mean.mean == pytest.approx(-90.0) and mean.se == pytest.approx(40.0)
    assert mean.ahead == 0
    assert paired_differences(by_label, final("val_mean"), False)["pdts"].ahead == 2
    assert paired_differences(by_label, final("val_mean"), True, reference="nope") == {}
    one = paired_differences({"erm": by_label["erm"], "pdts": by_label["pdts"][:1]},
                             final("val_mean"), True)["pdts"]
    assert one.seeds == (0,) and math.isnan(one.se)


def test_report_at_a_point_compares_runs_of_different_budgets(tmp_path):
    _lengthened(tmp_path)
    with pytest.warns(ReportWarning, match="different evaluation points"):
        write_report(tmp_path, plots=False)  # as they are: seed 1 has one more evaluation
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReportWarning)
        path = write_report(tmp_path, out=tmp_path / "at", plots=False, at=200, span_from=100)
    text = Path(path["markdown"]).read_text()
    assert "first evaluation at or past iteration 200" in text
    assert "| erm | 2 | 90.000 ± 10.000 |" in text  # val_mean = 2 * tail: 80, 100
    # pdts - erm on val_cvar0.9 at 200: -10, +30; over 100-200: 22.5 - 25, 55 - 35
    assert "| pdts | 2 | +20.000 ± 40.000 | 1/2 | +10.000 ± 20.000 | 1/2 |" in text
    assert "| erm | 60.000 ± 10.000 | 30.000 ± 5.000 |  |  |  |  |" in text
    assert "| pdts | 77.500 ± 32.500 | 38.750 ± 16.250 | +17.500 ± 22.500 | 1/2 | " \
           "+8.750 ± 11.250 | 1/2 |" in text


def test_report_at_a_point_leaves_out_runs_that_ended_before_it(tmp_path):
    _lengthened(tmp_path)
    with pytest.warns(ReportWarning, match=r"2 run\(s\) have no evaluation at or past "
                                           "iteration 300"):
        path = write_report(tmp_path, out=tmp_path / "at", plots=False, at=300)
    text = Path(path["markdown"]).read_text()
    assert "| erm | 1 | **180.000** |" in text and "| pdts | 1 | 40.000 |" in text
    with pytest.raises(pdts.InputDataError, match="`at` must be a point some run reached"):
        write_report(tmp_path, plots=False, at=301)
    with pytest.raises(pdts.InputDataError, match="`span_from` must be an iteration"):
        write_report(tmp_path, plots=False, span_from=-5)
