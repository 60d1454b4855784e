"""End-to-end sinusoid benchmark through the CLI: every method, kill + resume, report."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

import pdts
from pdts.cli import main

TINY = ["--set", "iterations=30", "--set", "eval_every=10", "--set", "log_every=5",
        "--set", "test_tasks=50", "--set", "validation_tasks=20", "--set", "eval_points=50"]


def _run(out, method, seed=0, extra=()):
    return main(["run", "sinusoid", "--method", method, "--seed", str(seed), "--out", str(out),
                 "--quiet", *TINY, *extra])


@pytest.mark.parametrize("method", pdts.available_samplers())
def test_every_method_runs_end_to_end(tmp_path, method):
    assert _run(tmp_path, method) == 0
    run_dir = tmp_path / method / "seed0"
    result = json.loads((run_dir / "result.json").read_text())
    assert result["method"] == method and result["iterations"] == 30
    assert len(result["final_test_per_task"]) == 50
    assert result["final"]["iteration"] == 30
    expected_evals = 30 * (32 if method == "drm" else 16)
    assert result["evaluations"] == expected_evals
    config = json.loads((run_dir / "config.json").read_text())
    assert config["method"] == method and config["seed"] == 0
    kinds = [json.loads(line)["kind"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert kinds.count("eval") == 4 and kinds.count("train") == 6
    # a second invocation without --resume refuses to overwrite
    assert _run(tmp_path, method) == 2


def test_paper_preset_differs_where_documented():
    bench = pdts.benchmarks.registry.get_benchmark("sinusoid")
    ours, paper = bench.resolve("gdrm", 0), bench.resolve("gdrm", 0, preset="paper")
    assert paper["validation_tasks"] == 0 and ours["validation_tasks"] == 1000
    assert paper["shared_data_stream"] and not ours["shared_data_stream"]
    assert paper["sampler"]["eta"] == 0.001
    pdts_cfg = bench.resolve("pdts", 0)
    assert pdts_cfg["sampler"]["pool_size"] == 512 and pdts_cfg["iterations"] == 20000
    assert bench.resolve("pdts", 0, overrides={"gamma": 5})["sampler"]["gamma"] == 5
    with pytest.raises(pdts.UnknownNameError, match="gama"):
        bench.resolve("pdts", 0, overrides={"gama": 5})


def test_seeds_differ_and_repeat(tmp_path):
    _run(tmp_path / "a", "pdts", seed=1)
    _run(tmp_path / "b", "pdts", seed=1)
    _run(tmp_path / "c", "pdts", seed=2)
    read = lambda d, s: json.loads((tmp_path / d / "pdts" / f"seed{s}" / "result.json").read_text())
    assert read("a", 1)["final_test_per_task"] == read("b", 1)["final_test_per_task"]
    assert read("a", 1)["final_test_per_task"] != read("c", 2)["final_test_per_task"]


def test_killed_run_resumes_to_the_same_result(tmp_path):
    args = ["--set", "iterations=400", "--set", "eval_every=100", "--set", "log_every=50",
            "--set", "test_tasks=100", "--set", "validation_tasks=50", "--set", "eval_points=100"]
    cmd = [sys.executable, "-m", "pdts", "run", "sinusoid", "--method", "mpts", "--seed", "4",
           "--quiet", *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run(cmd + ["--out", str(tmp_path / "full")], check=True, env=env)

    victim = subprocess.Popen(cmd + ["--out", str(tmp_path / "killed")], env=env)
    checkpoint = tmp_path / "killed" / "mpts" / "seed4" / "checkpoint.pt"
    deadline = time.time() + 120
    while not checkpoint.exists() and time.time() < deadline:
        time.sleep(0.05)
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    killed_dir = checkpoint.parent
    assert not (killed_dir / "result.json").exists(), "the run finished before it was killed"
    subprocess.run(cmd + ["--out", str(tmp_path / "killed"), "--resume"], check=True, env=env)

    full_dir = tmp_path / "full" / "mpts" / "seed4"
    a = json.loads((full_dir / "result.json").read_text())
    b = json.loads((killed_dir / "result.json").read_text())
    assert a["final"] == b["final"] and a["final_test_per_task"] == b["final_test_per_task"]
    assert a["selected"] == b["selected"]
    assert (full_dir / "metrics.jsonl").read_text() == (killed_dir / "metrics.jsonl").read_text()


def test_grid_resume_skips_finished_runs(tmp_path):
    grid = ["grid", "sinusoid", "--methods", "erm", "pdts", "--seeds", "0", "1",
            "--out", str(tmp_path), "--workers", "2", "--quiet", *TINY]
    assert main(grid) == 0
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("result.json")}
    assert len(stamps) == 4
    assert main(grid) == 2  # refuses without --resume
    assert main(grid + ["--resume"]) == 0
    assert stamps == {p: p.stat().st_mtime_ns for p in tmp_path.rglob("result.json")}


def test_sweep_labels_runs(tmp_path):
    assert main(["grid", "sinusoid", "--methods", "pdts", "--seeds", "0", "--out", str(tmp_path),
                 "--backend", "serial", "--quiet", "--sweep", "gamma=0,5", *TINY]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pdts__gamma=0", "pdts__gamma=5"]
    cfg = json.loads((tmp_path / "pdts__gamma=5" / "seed0" / "config.json").read_text())
    assert cfg["sampler"]["gamma"] == 5 and cfg["label"] == "pdts__gamma=5"
