import warnings
from pathlib import Path

import pytest

import pdts
from pdts.reporting import ReportWarning, write_report
from pdts.runs import RunDir

from synthetic_runs import (
    LOSS_META, eval_record, loss_runs, old_runs, return_runs, sweep_runs, write_run,
)


def test_everything_in_one_report(tmp_path):
    pytest.importorskip("matplotlib")
    for write in (loss_runs, return_runs, sweep_runs, old_runs):
        write(tmp_path)
    RunDir(tmp_path / "toy-loss" / "erm" / "seed9").start({"method": "erm"}, resume=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReportWarning)  # complete runs: nothing to warn about
        paths = write_report(tmp_path, out=tmp_path / "report")
    text = Path(paths["markdown"]).read_text()
    assert Path(paths["markdown"]) == tmp_path / "report" / "report.md"
    for bench in ("old-bench", "toy-loss", "toy-return"):
        assert f"## {bench}: final evaluation" in text
    order = [text.index(f"| pdts__gamma={v} |") for v in ("0.5", "2", "10")]
    assert order == sorted(order)  # natural order: as strings 10 would come before 2
    assert "1 run(s) not finished (not in the table): toy-loss/erm/seed9" in text
    for name in ("toy-loss_task_histogram", "toy-loss_sweep_gamma", "toy-return_ood",
                 "toy-loss_pearson", "old-bench_curves"):
        assert Path(paths[name]).read_bytes()[:4] == b"\x89PNG"
        assert f"![{name}]({name}.png)" in text


def test_no_plots_and_a_seeded_reproducible_table(tmp_path):
    loss_runs(tmp_path)
    first = Path(write_report(tmp_path, plots=False, seed=5)["markdown"]).read_text()
    again = Path(write_report(tmp_path, plots=False, seed=5)["markdown"]).read_text()
    other = Path(write_report(tmp_path, plots=False, seed=6)["markdown"]).read_text()
    assert first == again and first != other and "![" not in first


def test_empty_metrics_warns_and_the_run_stays_in_the_table(tmp_path):
    return_runs(tmp_path)
    empty = tmp_path / "toy-return" / "erm" / "seed1" / "metrics.jsonl"
    empty.write_text("")
    with pytest.warns(ReportWarning, match=f"{empty} is empty"):
        text = Path(write_report(tmp_path, plots=False)["markdown"]).read_text()
    assert "| erm | 2 | **150.000 ± 50.000** |" in text


def test_no_learning_curves_at_all_is_a_warning_not_an_empty_figure(tmp_path):
    pytest.importorskip("matplotlib")
    write_run(tmp_path, "toy", "erm", 0, meta=LOSS_META, final=eval_record("test", 5, 1, 2),
              evals=[])
    with pytest.warns(ReportWarning) as caught:
        paths = write_report(tmp_path)
    assert "toy_curves" not in paths
    assert any("no run logged evaluations" in str(w.message) for w in caught)


def test_different_evaluation_points_in_a_group_warn(tmp_path):
    final = eval_record("test", 20, 1.0, 2.0)
    write_run(tmp_path, "toy", "pdts", 0, meta=LOSS_META, final=final,
              evals=[eval_record("test", 10, 2.0, 3.0), final])
    write_run(tmp_path, "toy", "pdts", 1, meta=LOSS_META, final=final,
              evals=[eval_record("test", 5, 2.0, 3.0), final])
    with pytest.warns(ReportWarning, match="toy / pdts: runs logged different evaluation "
                                           "points .evaluation 1 at iteration 5 to 10"):
        write_report(tmp_path, plots=False)


def _batched_run(root, seed, evals, batch_ends):
    """A run whose iterations end at `batch_ends` (train records), evaluated at `evals`."""
    records = [eval_record("test", it, 2.0, 3.0) for it in evals]
    train = [{"iteration": it, "kind": "train"} for it in batch_ends]
    write_run(root, "toy", "drm", seed, meta=LOSS_META, final=records[-1], evals=records,
              train=train)


def test_evaluations_late_by_less_than_a_batch_are_one_schedule(tmp_path):
    # every 100 iterations, at the first batch boundary past the point: DRM's batches of
    # episodes make runs of one schedule fire up to a batch late (here 0-40 past the point)
    _batched_run(tmp_path, 0, [0, 104, 201], [0, 30, 60, 90, 104, 140, 175, 201])
    _batched_run(tmp_path, 1, [0, 140, 230], [0, 50, 95, 140, 190, 230])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReportWarning)
        write_report(tmp_path, plots=False)


def test_evaluations_of_two_schedules_warn_even_with_batch_boundaries(tmp_path):
    # every 100 against every 150, both at each boundary of batches of 10 iterations
    _batched_run(tmp_path, 0, [0, 100, 200], list(range(0, 201, 10)))
    _batched_run(tmp_path, 1, [0, 150, 300], list(range(0, 301, 10)))
    with pytest.warns(ReportWarning, match="evaluation 2 at iteration 100 to 150"):
        write_report(tmp_path, plots=False)


def test_report_on_a_directory_without_results_is_a_clear_error(tmp_path):
    with pytest.raises(pdts.InputDataError, match="must contain finished runs"):
        write_report(tmp_path)
    with pytest.raises(pdts.InputDataError, match="must be an existing directory"):
        write_report(tmp_path / "nowhere")


def test_rename_merges_runs_of_one_configuration_made_under_two_labels(tmp_path):
    # seeds 0-1 from a sweep, seed 2 from a later run with a tag: one configuration, one row
    for seed, label in ((0, "pdts__gamma=1"), (1, "pdts__gamma=1"), (2, "pdts____gamma=1")):
        final = eval_record("test", 10, 1.0 + seed, 3.0)
        write_run(tmp_path, "toy-loss", label, seed, meta=LOSS_META, final=final,
                  final_per_task=[1.0, 2.0])
    rename = {"pdts__gamma=1": "pdts-g1", "pdts____gamma=1": "pdts-g1"}
    text = Path(write_report(tmp_path, plots=False, rename=rename)["markdown"]).read_text()
    assert "| pdts-g1 | 3 | **2.000 ± 0.577** |" in text and "gamma=1 |" not in text
    before = Path(tmp_path / "toy-loss" / "pdts__gamma=1" / "seed0" / "result.json").read_text()
    assert '"label": "pdts__gamma=1"' in before  # the run folders are untouched
    with pytest.raises(pdts.errors.InputDataError, match="`rename` labels must name runs"):
        write_report(tmp_path, plots=False, rename={"nope": "x"})
