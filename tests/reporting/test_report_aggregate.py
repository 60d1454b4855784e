import math
from pathlib import Path

import numpy as np
import pytest

from pdts.reporting.aggregate import (
    curve, group_runs, headline, iqm, mean_se, metric_columns, stratified_bootstrap_ci,
    summarise, sweeps, table,
)
from pdts.reporting.load import Run, load_runs
from pdts.reporting.schema import Metadata

from synthetic_runs import LOSS_META, eval_record, write_run


def test_mean_and_standard_error_match_hand_computed_values():
    # mean 3; deviations -2, -1, 3 -> sample variance 14 / 2 = 7; s.e. = sqrt(7 / 3)
    mean, se = mean_se([1.0, 2.0, 6.0])
    assert mean == pytest.approx(3.0) and se == pytest.approx(1.527525, abs=1e-6)
    assert math.isnan(mean_se([4.0])[1])


def test_iqm_drops_a_quarter_at_each_end():
    assert iqm([100.0, 1.0, 2.0, 3.0, 4.0]) == pytest.approx(3.0)  # (2 + 3 + 4) / 3
    assert iqm([-100.0, 1, 2, 3, 4, 5, 6, 100]) == pytest.approx(3.5)  # (2 + 3 + 4 + 5) / 4
    assert iqm([1.0, 5.0, 9.0]) == pytest.approx(5.0)  # n < 4: nothing dropped


def test_bootstrap_interval_of_two_values_is_their_range():
    # resampled means of {0, 1}: 0 (p 1/4), 0.5 (p 1/2), 1 (p 1/4) -> 2.5% and 97.5% at 0 and 1
    assert stratified_bootstrap_ci([0.0, 1.0], np.mean) == (0.0, 1.0)


def test_bootstrap_is_stratified_and_reproducible():
    # each stratum is constant, so a stratified resample always averages 1 and 3 equally
    scores = np.array([[1.0, 3.0]] * 4)
    assert stratified_bootstrap_ci(scores, np.mean) == (2.0, 2.0)
    values = [0.3, 1.1, 0.7, 2.5, 0.9]
    a = stratified_bootstrap_ci(values, iqm, seed=7)
    assert a == stratified_bootstrap_ci(values, iqm, seed=7)
    assert a != stratified_bootstrap_ci(values, iqm, seed=8)


def test_summary_intervals_contain_their_estimates():
    cell = summarise([0.3, 1.1, 0.7, 2.5, 0.9], resamples=500, seed=3)
    assert cell.n == 5 and cell.mean == pytest.approx(1.1)
    assert 0.3 <= cell.ci[0] < cell.mean < cell.ci[1] <= 2.5
    assert cell.iqm == pytest.approx(0.9)  # (0.7 + 0.9 + 1.1) / 3
    assert cell.iqm_ci[0] <= cell.iqm <= cell.iqm_ci[1]
    single = summarise([2.0])
    assert single.mean == 2.0 and all(math.isnan(v) for v in (*single.ci, *single.iqm_ci))


def test_table_groups_seeds_and_columns_follow_the_metric_split(tmp_path):
    for seed, (mean, tail) in enumerate([(1.0, 4.0), (2.0, 5.0), (6.0, 9.0)]):
        write_run(tmp_path, "toy", "pdts", seed, meta=LOSS_META,
                  final=eval_record("test", 10, mean, tail))
    groups = group_runs(load_runs(tmp_path))
    runs = groups["toy"]["pdts"]
    columns = metric_columns(runs)
    assert columns == ["test_mean", "test_cvar0.5", "test_cvar0.9"]
    cell = table(groups["toy"], "final", columns)["pdts"]["test_cvar0.9"]
    assert cell.n == 3 and cell.mean == pytest.approx(6.0)
    assert cell.se == pytest.approx(1.527525, abs=1e-6)  # same spread as 1, 2, 6


def test_frame_is_tidy(tmp_path):
    pd = pytest.importorskip("pandas")
    from pdts.reporting.aggregate import frame

    for seed in (0, 1):
        write_run(tmp_path, "toy", "erm", seed, meta=LOSS_META,
                  final=eval_record("test", 10, 1.0 + seed, 3.0))
    df = frame(load_runs(tmp_path))
    assert isinstance(df, pd.DataFrame) and len(df) == 2
    assert df.groupby("label")["test_mean"].mean()["erm"] == pytest.approx(1.5)


def test_sweeps_parse_grid_labels_and_ignore_single_values():
    labels = ["erm", "pdts__gamma=10", "pdts__gamma=2", "mpts__gamma=2", "pdts__pool=32"]
    found = sweeps(labels)
    assert set(found) == {"gamma"}  # one pool value is not a sweep
    assert found["gamma"]["pdts"] == [(2.0, "pdts__gamma=2"), (10.0, "pdts__gamma=10")]
    two_keys = sweeps(["pdts__gamma=1__pool=8", "pdts__gamma=2__pool=8",
                       "pdts__gamma=1__pool=16"])
    assert set(two_keys["gamma"]) == {"pdts__pool=8", "pdts__pool=16"}
    assert two_keys["pool"]["pdts__gamma=1"] == [(8.0, "pdts__gamma=1__pool=8"),
                                                  (16.0, "pdts__gamma=1__pool=16")]


def _run(evals, train=()):
    metrics = [{"iteration": i, "kind": "eval", "test_mean": v} for i, v in evals]
    metrics += [{"iteration": i, "kind": "train", "pearson": v} for i, v in train]
    return Run(Path("."), {}, {}, metrics, Metadata())


def test_curves_align_evaluations_by_order_and_bin_sparse_diagnostics():
    # RL evaluations fire a few steps past each schedule point: aligned by order
    a = _run([(0, 1.0), (100_003, 3.0)], [(10, 0.2), (90_000, 0.6)])
    b = _run([(0, 3.0), (100_011, 5.0)], [(50_000, 0.4)])
    c = curve([a, b], "test_mean")
    assert np.allclose(c.x, [0, 100_007]) and np.allclose(c.mean, [2.0, 4.0])
    assert np.allclose(c.se, [1.0, 1.0])  # std([1, 3], ddof=1) / sqrt(2)
    # diagnostics at different steps: averaged in common bins, empty bins left out
    c = curve([a, b], "pearson", "train")
    assert len(c) == 3 and np.allclose(sorted(c.mean), [0.2, 0.4, 0.6])


def test_a_run_without_records_does_not_empty_the_curve():
    full = _run([(0, 1.0), (10, 2.0)])
    empty = _run([])
    c = curve([full, empty], "test_mean")
    assert np.allclose(c.mean, [1.0, 2.0])


def test_headline_columns_are_the_mean_and_the_worst_tail():
    assert headline(["val_mean", "val_cvar0.5", "val_cvar0.95", "val_cvar0.9"]) == \
        ["val_mean", "val_cvar0.95"]
    assert headline(["test_cvar0.5"]) == ["test_cvar0.5"] and headline([]) == []
