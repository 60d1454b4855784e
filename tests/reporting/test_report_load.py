import pytest

import pdts
from pdts.reporting import ReportWarning, load_runs
from pdts.reporting.load import pending

from synthetic_runs import LOSS_META, eval_record, write_run


def _run(tmp_path, **kwargs):
    final = eval_record("test", 20, 1.0, 2.0)
    evals = [eval_record("test", 10, 2.0, 3.0), final]
    return write_run(tmp_path, "toy", "pdts", 0, final=final,
                     **{"meta": LOSS_META, "evals": evals, **kwargs})


def test_reads_config_result_metrics_and_metadata(tmp_path):
    _run(tmp_path)
    (run,) = load_runs(tmp_path)
    assert (run.benchmark, run.label, run.method) == ("toy", "pdts", "pdts")
    assert [r["iteration"] for r in run.metrics] == [10, 20]
    assert run.meta.metric.name == "test MSE" and not run.meta.metric.higher_is_better
    assert run.meta.axis_name(1) == "phase" and run.meta.axis_name(2) == "task dimension 2"


def test_empty_metrics_file_warns_and_keeps_the_run(tmp_path):
    run = _run(tmp_path)
    run.metrics_path.write_text("")
    with pytest.warns(ReportWarning, match="metrics.jsonl is empty") as caught:
        (loaded,) = load_runs(tmp_path)
    assert loaded.metrics == []
    assert caught[0].filename == __file__  # points at the caller, not at reporting's insides


def test_torn_or_short_metrics_warn_naming_the_file(tmp_path):
    run = _run(tmp_path)
    lines = run.metrics_path.read_text().splitlines()
    run.metrics_path.write_text(lines[0] + "\n" + lines[1][:15] + "\n")  # crash mid-line
    with pytest.warns(ReportWarning) as caught:
        (loaded,) = load_runs(tmp_path)
    messages = [str(w.message) for w in caught]
    assert any("skipped 1 unreadable line(s) (line 2)" in m and str(run.metrics_path) in m
               for m in messages)
    assert any("ends at iteration 10" in m and "final evaluation is at iteration 20" in m
               for m in messages)
    assert len(loaded.metrics) == 1


def test_damaged_result_is_an_error_naming_the_file(tmp_path):
    run = _run(tmp_path)
    run.result_path.write_text(run.result_path.read_text()[:40])
    with pytest.raises(pdts.InputDataError, match="result.json` must be valid JSON") as info:
        load_runs(tmp_path)
    assert str(run.result_path) in str(info.value)


def test_malformed_metadata_is_an_error(tmp_path):
    _run(tmp_path, meta={**LOSS_META, "metric": {"name": "x", "higher_is_better": "yes"}})
    with pytest.raises(pdts.InputDataError, match="higher_is_better.*must be true or false"):
        load_runs(tmp_path)


def test_old_results_get_generic_metadata(tmp_path):
    final = eval_record("test", 5, 1.0, 2.0)
    write_run(tmp_path, "old", "erm", 0, meta=None, final=final, higher_is_better=True,
              final_test_per_task=[1.0, 2.0], ood={"power": [1, 2], "ret": [3, 4]},
              train=[{"iteration": 5, "kind": "train", "pearson": 0.3}])
    with pytest.warns(ReportWarning, match="OOD plot is left out"):
        (run,) = load_runs(tmp_path)
    meta = run.meta
    assert meta.legacy and meta.metric.name == "metric" and meta.metric.higher_is_better
    assert meta.budget_unit == "iteration" and meta.pearson and meta.ood is None


def test_unfinished_runs_are_pending(tmp_path):
    _run(tmp_path)
    pdts.runs.RunDir(tmp_path / "toy" / "erm" / "seed0").start({"method": "erm"}, resume=False)
    assert [p.name for p in pending(tmp_path)] == ["seed0"] and len(load_runs(tmp_path)) == 1
