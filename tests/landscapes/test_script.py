"""benchmarks/landscapes.py end to end on a tiny grid (one worker, so no process pool)."""

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "landscapes.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("landscapes_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_grid_writes_a_line_per_run_resumes_and_prints_tables(script, tmp_path, capsys):
    out = tmp_path / "results.jsonl"
    argv = ["--families", "narrow_bump", "pool", "--methods", "erm", "drm", "--budgets", "3",
            "5", "--seeds", "0", "1", "--workers", "1", "--out", str(out),
            "--variant", 'drm75=drm:{"alpha": 0.75}']
    assert script.main(argv) == 0
    records = _lines(out)
    assert len(records) == 2 * 3 * 2 * 2  # families x labels x seeds x budgets
    assert {r["label"] for r in records} == {"erm", "drm", "drm75"}
    drm75 = [r for r in records if r["label"] == "drm75"]
    assert all(r["settings"] == {"alpha": 0.75} and r["method"] == "drm" for r in drm75)
    assert {r["metrics"]["evaluations"] for r in drm75 if r["budget"] == 5} == {5 * 64}
    printed = capsys.readouterr().out
    assert "## narrow_bump" in printed and "## pool" in printed
    assert "| 5 | drm75 |" in printed and "**drm** @ 3: beats ERM on" in printed

    assert script.main(argv) == 0  # everything is in the file: nothing reruns
    assert len(_lines(out)) == len(records)
    assert script.main(argv[:-2] + ["--seeds", "0", "1", "2"]) == 0  # only seed 2 is new
    assert len(_lines(out)) == len(records) + 2 * 2 * 2


def test_method_settings_label_and_bad_json(script, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    assert script.main(["--families", "wide_bump", "--methods", "erm", "--method", "gdrm",
                        "--settings", '{"eta": 5}', "--label", "gdrm-eta5", "--budgets", "2",
                        "--seeds", "0", "--workers", "1", "--out", str(out)]) == 0
    assert {r["label"] for r in _lines(out)} == {"erm", "gdrm-eta5"}
    with pytest.raises(SystemExit, match="JSON object"):
        script.main(["--method", "pdts", "--settings", "{gamma: 2}", "--out", str(out)])
    with pytest.raises(SystemExit, match="need --method"):
        script.main(["--settings", "{}", "--out", str(out)])


def test_plots_flag_draws_one_png_per_family(script, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    assert script.main(["--families", "ridge", "pool", "--methods", "erm", "drm", "--budgets",
                        "2", "--seeds", "0", "--workers", "1", "--out",
                        str(tmp_path / "r.jsonl"), "--plots", str(tmp_path / "plots"),
                        "--plot-budget", "3"]) == 0
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["pool.png", "ridge.png"]
    assert "plot: " in capsys.readouterr().out


def test_a_failing_sampler_is_reported_and_not_recorded(script, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    code = script.main(["--families", "ridge", "--methods", "erm", "--method", "drm",
                        "--settings", '{"alpha": 5}', "--budgets", "2", "--seeds", "0",
                        "--workers", "1", "--out", str(out)])
    assert code == 1
    assert {r["label"] for r in _lines(out)} == {"erm"}
    assert "1 run(s) FAILED" in capsys.readouterr().out
