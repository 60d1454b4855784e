from pathlib import Path

import numpy as np
import pytest

import pdts
from pdts.report import write_report
from pdts.runs import RunDir


def _fixture(root: Path):
    """Two methods x two seeds of hand-made sinusoid-like runs with known numbers."""
    rng = np.random.default_rng(0)
    for label, offset in (("erm", 1.0), ("pdts", 0.5)):
        for seed in (0, 1):
            run = RunDir(root / label / f"seed{seed}")
            run.start({"benchmark": "sinusoid-v0", "method": label, "seed": seed,
                       "label": label}, resume=False)
            for it in (0, 10, 20):
                run.log({"iteration": it, "kind": "eval", "test_mean": offset + seed + 10 - it / 10,
                         "test_cvar0.5": 1.0, "test_cvar0.7": 2.0, "test_cvar0.9": 3.0})
                run.log({"iteration": it, "kind": "train", "pearson": 0.1 * it / 10})
            final = {"iteration": 20, "kind": "eval", "test_mean": offset + seed,
                     "test_cvar0.5": offset + 1, "test_cvar0.7": offset + 2,
                     "test_cvar0.9": offset + 3 + seed}
            hist = np.zeros((2, 4, 4))
            hist[1, seed, 2] = 5
            run.finish({"benchmark": "sinusoid-v0", "method": label, "label": label, "seed": seed,
                        "final": final, "final_test_per_task": rng.random(20).tolist(),
                        "selected": {"iteration": 20, "metrics": final}, "evaluations": 320,
                        "selected_task_histogram": hist.tolist(),
                        "timing": {"maml_s": 1.0, "sampler_s": 2.0, "eval_s": 3.0}})
    RunDir(root / "erm" / "seed9").start({"benchmark": "sinusoid-v0", "method": "erm",
                                          "seed": 9}, resume=False)  # unfinished


def test_report_table_and_plots(tmp_path):
    _fixture(tmp_path)
    paths = write_report(tmp_path)
    text = Path(paths["markdown"]).read_text()
    # erm mean over seeds: (1.0 + 2.0) / 2 = 1.5, s.e. = std([1, 2], ddof=1) / sqrt(2) = 0.5
    assert "| erm | 2 | 1.500 ± 0.500 |" in text
    assert "| pdts | 2 | **1.000 ± 0.500** |" in text  # lower is better -> bold
    assert "1 run(s) not finished" in text and "erm/seed9" in text
    for key in ("curves", "cvar_alpha", "task_histogram", "pearson"):
        png = Path(paths[f"sinusoid-v0_{key}"])
        assert png.exists() and png.read_bytes()[:4] == b"\x89PNG"


def test_report_on_empty_dir_is_a_clear_error(tmp_path):
    with pytest.raises(pdts.InputDataError, match="must contain finished runs"):
        write_report(tmp_path)


def test_sweep_labels_sort_naturally_and_get_a_sweep_plot(tmp_path):
    for value in (10, 2, 0):
        label = f"pdts__gamma={value}"
        run = RunDir(tmp_path / label / "seed0")
        run.start({"benchmark": "sinusoid-v0", "method": "pdts", "seed": 0, "label": label},
                  resume=False)
        final = {"iteration": 1, "kind": "eval", "test_mean": 1.0 + value,
                 "test_cvar0.5": 1.0, "test_cvar0.7": 1.0, "test_cvar0.9": 2.0}
        run.log(final)
        run.finish({"benchmark": "sinusoid-v0", "method": "pdts", "label": label, "seed": 0,
                    "final": final, "final_test_per_task": [1.0, 2.0]})
    paths = write_report(tmp_path)
    text = Path(paths["markdown"]).read_text()
    order = [text.index(f"| pdts__gamma={v} |") for v in (0, 2, 10)]
    assert order == sorted(order)
    assert Path(paths["sinusoid-v0_sweep_gamma"]).read_bytes()[:4] == b"\x89PNG"


def test_rl_curves_align_evaluations_and_bin_sparse_diagnostics():
    from pdts.report import Run, _curves

    def run(evals, train):
        metrics = [{"iteration": i, "kind": "eval", "test_mean": v} for i, v in evals]
        metrics += [{"iteration": i, "kind": "train", "pearson": v} for i, v in train]
        return Run(Path("."), {"method": "pdts"}, {}, metrics)

    # evaluations fire at slightly different steps in each run: aligned by order
    a = run([(0, 1.0), (100_003, 3.0)], [(10, 0.2), (90_000, 0.6)])
    b = run([(0, 3.0), (100_011, 5.0)], [(50_000, 0.4)])
    x, mean, se = _curves([a, b], "test_mean", "eval")
    assert np.allclose(x, [0, 100_007]) and np.allclose(mean, [2.0, 4.0])
    assert np.allclose(se, [1.0, 1.0])
    # sparse diagnostics at different steps: averaged in common bins, empty bins left out
    x, mean, _ = _curves([a, b], "pearson", "train")
    assert len(x) == 3 and np.allclose(sorted(mean), [0.2, 0.4, 0.6])
