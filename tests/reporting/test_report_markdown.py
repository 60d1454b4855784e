from pathlib import Path

from pdts.reporting import load_runs
from pdts.reporting.aggregate import group_runs
from pdts.reporting.markdown import render

from synthetic_runs import (
    LOSS_META, RETURN_META, eval_record, loss_runs, old_runs, return_runs, write_run,
)


def _render(root: Path) -> str:
    return render(root, group_runs(load_runs(root)), [], resamples=200, confidence=0.95, seed=0)


def test_bold_marks_the_lowest_loss(tmp_path):
    loss_runs(tmp_path)
    text = _render(tmp_path)
    assert "## toy-loss: final evaluation (test MSE, lower is better)" in text
    # s.e.: sqrt(7 / 3) = 1.528 for erm; std(0.5, 1, 1.5) / sqrt(3) = 0.289 for pdts
    assert "| erm | 3 | 3.000 ± 1.528 | 5.000 ± 3.055 | 6.000 ± 3.055 | 100 | 20 |" in text
    assert "| pdts | 3 | **1.000 ± 0.289** | **1.000 ± 0.577** | **2.000 ± 0.577** |" in text
    assert "| method | seeds | mean | cvar0.5 | cvar0.9 | evaluations | budget (iteration) |" \
        in text


def test_bold_marks_the_highest_return_per_column(tmp_path):
    return_runs(tmp_path)
    text = _render(tmp_path)
    assert "(validation return, higher is better)" in text
    assert "| erm | 2 | **150.000 ± 50.000** | 19.000 ± 10.000 | 20.000 ± 10.000 |" in text
    assert "| pdts | 2 | 60.000 ± 10.000 | **49.000 ± 10.000** | **50.000 ± 10.000** |" in text
    assert "budget (env steps)" in text


def test_a_method_with_fewer_seeds_is_not_marked_best(tmp_path):
    # mpts has one seed, better than both 3-seed means: the bold stays with the best 3-seed row
    loss_runs(tmp_path)
    final = eval_record("test", 20, 0.1, 0.2)
    write_run(tmp_path, "toy-loss", "mpts", 0, meta=LOSS_META, final=final)
    text = _render(tmp_path)
    assert "| mpts | 1 | 0.100 |" in text and "**0.100" not in text
    assert "| pdts | 3 | **1.000 ± 0.289** | **1.000 ± 0.577** | **2.000 ± 0.577** |" in text


def test_interval_table_brackets_the_estimates(tmp_path):
    loss_runs(tmp_path)
    text = _render(tmp_path)
    assert "95% stratified-bootstrap intervals over seeds (200 resamples, seed 0)" in text
    row = next(line for line in text.splitlines() if line.startswith("| pdts | **["))
    cells = [c.strip("* ") for c in row.split("|")[2:-1]]
    low, high = map(float, cells[0].strip("[]").split(","))
    assert 0.5 <= low <= 1.0 <= high <= 1.5  # the mean 1 of 0.5, 1, 1.5
    iqm, bounds = cells[3].split(" ", 1)
    assert float(iqm) == 1.0  # three seeds: nothing trimmed


def test_timing_and_old_runs_without_metadata(tmp_path):
    old_runs(tmp_path)
    text = _render(tmp_path)
    assert "## old-bench: final evaluation (metric, lower is better)" in text
    assert "| erm | 2 | **1.500 ± 0.500** |" in text
    assert "| method | eval | train |" in text and "| erm | 1.0 s | 2.0 s (200.00 ms/it) |" in text


def _provenance(commit, dirty=False, torch="2.13.0"):
    return {"pdts": "0.1.0", "commit": commit, "dirty": dirty,
            "libraries": {"numpy": "2.4.6", "torch": torch}}


def test_code_table_names_the_commits_and_flags_a_mixed_row(tmp_path):
    from synthetic_runs import eval_record, write_run
    final = eval_record("test", 10, 1.0, 2.0)
    write_run(tmp_path, "b", "erm", 0, meta=None, final=final,
              provenance=_provenance("a" * 40))
    write_run(tmp_path, "b", "erm", 1, meta=None, final=final,
              provenance=_provenance("a" * 40), resumes=2,
              extensions=[{"from": 5, "to": 10}])
    write_run(tmp_path, "b", "pdts", 0, meta=None, final=final,
              provenance=_provenance("a" * 40))
    write_run(tmp_path, "b", "pdts", 1, meta=None, final=final,
              provenance=_provenance("b" * 40, dirty=True, torch="2.12.0"))
    text = _render(tmp_path)
    assert ("| erm | aaaaaaa (2) | numpy 2.4.6, torch 2.13.0 | 1 of 2 (1 extended, from budget "
            "5: see `result.<budget>.json` for the code of the first part) |") in text
    assert ("| pdts | **mixed**: aaaaaaa (1); bbbbbbb (uncommitted edits) (1) | **2 sets** "
            "| 0 of 2 |") in text


def test_no_code_table_for_runs_without_provenance(tmp_path):
    old_runs(tmp_path)
    assert "Code each run finished on" not in _render(tmp_path)


def test_steps_to_erm_best_average(tmp_path):
    # erm's seed-mean curve: 0, 40, 50 (best 50 at step 2000); pdts reaches 50 at 1000, mpts
    # never (its best is 45)
    from synthetic_runs import RETURN_META, eval_record, write_run
    curves = {"erm": [(0, 20), (30, 60), (50, 50)], "pdts": [(10, 30), (60, 80), (40, 40)],
              "mpts": [(0, 0), (45, 45), (40, 40)]}
    for label, per_seed in curves.items():
        for seed in (0, 1):
            evals = [eval_record("val", 1000 * k, float(v[seed]), 0.0)
                     for k, v in enumerate(per_seed)]
            write_run(tmp_path, "toy-return", label, seed, meta=RETURN_META, final=evals[-1],
                      evals=evals)
    text = _render(tmp_path)
    assert ("Steps to erm's best average (`val_mean` averaged over seeds at each evaluation; "
            "erm reaches 50.000 at 2000 env steps") in text
    # paired by seed: erm's own bests are 50 at 2000 (seed 0) and 60 at 1000 (seed 1); pdts
    # reaches both at 1000 (x2, x1: geometric mean x1.41), mpts neither
    assert "| erm | 2 | 2000 | x1.00 | - |" in text
    assert "| pdts | 2 | 1000 | x2.00 | 2 of 2, x1.41 (x1.00-x2.00) |" in text
    assert "| mpts | 2 | not within 2000 | - | 0 of 2 |" in text
    assert "fewer seeds" not in text
    evals = [eval_record("val", 1000 * k, float(v), 0.0) for k, v in enumerate((0, 60, 40))]
    write_run(tmp_path, "toy-return", "drm", 0, meta=RETURN_META, final=evals[-1], evals=evals)
    text = _render(tmp_path)
    assert "| drm | 1 | 1000 | x2.00 | 1 of 1, x2.00 (x2.00-x2.00) |" in text
    assert "drm: fewer seeds than erm" in text


def test_paired_steps_compare_each_seed_with_its_own_reference_run(tmp_path):
    from pdts.reporting.aggregate import paired_steps_to_best
    # a loss: erm seed 0 bottoms out at 5 at step 20, seed 1 at 8 at step 10; pdts seed 0 gets
    # to 5 at step 10 (x2), seed 1 never gets to 8; seed 2 has no erm run
    meta = {**RETURN_META, "metric": {**RETURN_META["metric"], "higher_is_better": False}}
    curves = {("erm", 0): (9, 7, 5), ("erm", 1): (9, 8, 9), ("pdts", 0): (9, 5, 6),
              ("pdts", 1): (9, 9, 9), ("pdts", 2): (1, 1, 1)}
    for (label, seed), values in curves.items():
        evals = [eval_record("val", 10 * k, float(v), 0.0) for k, v in enumerate(values)]
        write_run(tmp_path, "toy", label, seed, meta=meta, final=evals[-1], evals=evals)
    runs = load_runs(tmp_path)
    by_label = {label: [r for r in runs if r.result["method"] == label]
                for label in ("erm", "pdts")}
    found = paired_steps_to_best(by_label, "val_mean", higher_is_better=False)
    assert set(found) == {"pdts"}
    assert found["pdts"].seeds == (0, 1) and found["pdts"].reached == 1
    assert found["pdts"].ratios == (2.0,) and found["pdts"].geometric_mean() == 2.0


def test_no_steps_table_without_erm_or_with_one_evaluation(tmp_path):
    loss_runs(tmp_path)  # erm has three evaluations: a table
    assert "Steps to erm's best average" in _render(tmp_path)
    other = tmp_path / "one"
    return_runs(other)  # two evaluations each, erm present
    assert "Steps to erm's best average" in _render(other)
    single = tmp_path / "single"
    old_runs(single)  # one evaluation: nothing to time
    assert "Steps to" not in _render(single)


def test_success_rate_is_a_column_and_higher_is_best_even_for_a_loss(tmp_path):
    from synthetic_runs import LOSS_META, eval_record, write_run
    for label, success in (("erm", 0.5), ("pdts", 0.75)):
        final = {**eval_record("test", 10, 1.0 if label == "erm" else 2.0, 3.0),
                 "test_success": success}
        write_run(tmp_path, "toy-loss", label, 0, meta=LOSS_META, final=final)
    text = _render(tmp_path)
    assert "| method | seeds | mean | cvar0.5 | cvar0.9 | success | evaluations |" in text
    assert "| erm | 1 | **1.000** | **2.000** | **3.000** | 0.500 |" in text
    assert "| pdts | 1 | 2.000 | **2.000** | **3.000** | **0.750** |" in text


def test_risk_model_pcc_table_averages_each_run_then_the_seeds(tmp_path):
    from synthetic_runs import LOSS_META, eval_record, write_run
    final = eval_record("test", 20, 1.0, 2.0)
    # pdts: run means 0.2 and 0.4 (mean 0.3, s.e. 0.1); last records 0.3 and 0.5
    for seed, values in enumerate(([0.1, None, 0.3], [0.3, float("nan"), 0.5])):
        write_run(tmp_path, "toy-loss", "pdts", seed, meta=LOSS_META, final=final,
                  train=[{"iteration": 5 * (i + 1), "kind": "train", "pearson": v}
                         for i, v in enumerate(values)])
    write_run(tmp_path, "toy-loss", "erm", 0, meta=LOSS_META, final=final,
              train=[{"iteration": 5, "kind": "train", "loss": 1.0}])
    text = _render(tmp_path)
    assert "| method | seeds | over the run | last record |" in text
    assert "| pdts | 2 | 0.300 ± 0.100 | 0.400 ± 0.100 |" in text
    assert "| erm | 1 |" not in text.split("over the run | last record |")[1].split("\n\n")[0]


def test_no_pcc_table_without_pearson_records(tmp_path):
    old_runs(tmp_path)
    assert "Pearson correlation" not in _render(tmp_path)
