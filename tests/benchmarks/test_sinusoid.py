"""End-to-end sinusoid benchmark through the CLI: every method, kill + resume, report."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import pdts
from pdts.benchmarks.sinusoid_tasks import SINUSOID_SPACE
from pdts.cli import main
from pdts.samplers import make_sampler, method_info

TINY = ["--set", "iterations=30", "--set", "eval_every=10", "--set", "log_every=5",
        "--set", "test_tasks=50", "--set", "validation_tasks=20", "--set", "eval_points=50"]


def _run(out, method, seed=0, extra=()):
    return main(["run", "sinusoid", "--method", method, "--seed", str(seed), "--out", str(out),
                 "--quiet", *TINY, *extra])


def _result(run_dir):
    return json.loads((run_dir / "result.json").read_text())


@pytest.mark.parametrize("method", pdts.available_samplers())
def test_every_method_runs_end_to_end(tmp_path, method):
    assert _run(tmp_path, method) == 0
    run_dir = tmp_path / method / "seed0"
    result = _result(run_dir)
    config = json.loads((run_dir / "config.json").read_text())
    assert config["method"] == method and config["seed"] == 0
    assert result["method"] == method and result["budget"] == 30
    assert len(result["final_per_task"]) == 50
    assert result["final"]["iteration"] == 30
    per_iteration = make_sampler(method, SINUSOID_SPACE, batch_size=config["batch_size"],
                                 seed=0, **config["sampler"]).sample().shape[0]
    assert result["evaluations"] == 30 * per_iteration
    kinds = [json.loads(line)["kind"] for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert kinds.count("eval") == 4 and kinds.count("train") == 6
    # a second invocation without --resume leaves the finished run alone
    before = (run_dir / "result.json").read_bytes()
    _run(tmp_path, method)
    assert (run_dir / "result.json").read_bytes() == before


@pytest.mark.parametrize("method", ["erm", "pdts"])
def test_result_metadata_describes_the_run(tmp_path, method):
    assert _run(tmp_path, method) == 0
    result = _result(tmp_path / method / "seed0")
    meta = result["metadata"]
    assert meta["metric"] == {"name": "test MSE", "higher_is_better": False, "split": "test"}
    assert meta["budget_unit"] == "iteration"
    assert meta["axis_names"] == list(SINUSOID_SPACE.names) == meta["task_space"]["names"]
    assert meta["pearson"] == method_info(method).trains_risk_model
    counts = np.asarray(meta["histogram"]["counts"])
    bins = meta["histogram"]["bins"]
    assert counts.shape == (2, bins, bins) and counts.sum() == 30 * 16
    assert meta["histogram"]["extent"] == [[lo, hi] for lo, hi in
                                           zip(SINUSOID_SPACE.low, SINUSOID_SPACE.high)]
    assert set(result["timing"]) >= {"train_s", "eval_s", "checkpoint_s"}


@pytest.mark.parametrize("preset, split", [("default", "val"), ("paper-methods", "val"),
                                           ("paper", "test")])
def test_model_selection_follows_the_preset(tmp_path, preset, split):
    extra = ["--preset", preset]
    if preset == "paper":
        extra += ["--set", "validation_tasks=0"]
    assert _run(tmp_path, "erm", extra=extra) == 0
    result = _result(tmp_path / "erm" / "seed0")
    evals = [json.loads(line) for line in
             (tmp_path / "erm" / "seed0" / "metrics.jsonl").read_text().splitlines()]
    evals = [r for r in evals if r["kind"] == "eval"]
    key = f"{split}_mean"
    assert result["selected"]["metric"] == key
    assert result["selected"]["score"] == min(r[key] for r in evals)
    assert result["preset"] == preset


def test_overrides_reach_the_sampler():
    bench = pdts.benchmarks.registry.get_benchmark("sinusoid")
    assert bench.resolve("pdts", 0, overrides={"gamma": 5})["sampler"]["gamma"] == 5
    with pytest.raises(pdts.UnknownNameError, match="gama"):
        bench.resolve("pdts", 0, overrides={"gama": 5})


def test_seeds_differ_and_repeat(tmp_path):
    _run(tmp_path / "a", "pdts", seed=1)
    _run(tmp_path / "b", "pdts", seed=1)
    _run(tmp_path / "c", "pdts", seed=2)
    read = lambda d, s: json.loads((tmp_path / d / "pdts" / f"seed{s}" / "result.json").read_text())
    assert read("a", 1)["final_per_task"] == read("b", 1)["final_per_task"]
    assert read("a", 1)["final_per_task"] != read("c", 2)["final_per_task"]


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
    assert b["resumes"] == 1
    assert {k: v for k, v in a.items() if k not in ("timing", "resumes")} == \
        {k: v for k, v in b.items() if k not in ("timing", "resumes")}
    assert (full_dir / "metrics.jsonl").read_text() == (killed_dir / "metrics.jsonl").read_text()


def test_grid_resume_skips_finished_runs(tmp_path):
    grid = ["grid", "sinusoid", "--methods", "erm", "pdts", "--seeds", "0", "1",
            "--out", str(tmp_path), "--workers", "2", "--quiet", *TINY]
    assert main(grid) == 0
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("result.json")}
    assert len(stamps) == 4
    main(grid)  # without --resume: refused or skipped, never rerun
    assert main(grid + ["--resume"]) == 0
    assert stamps == {p: p.stat().st_mtime_ns for p in tmp_path.rglob("result.json")}


def test_sweep_labels_runs(tmp_path):
    assert main(["grid", "sinusoid", "--methods", "pdts", "--seeds", "0", "--out", str(tmp_path),
                 "--backend", "serial", "--quiet", "--sweep", "gamma=0,5", *TINY]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pdts__gamma=0", "pdts__gamma=5"]
    cfg = json.loads((tmp_path / "pdts__gamma=5" / "seed0" / "config.json").read_text())
    assert cfg["sampler"]["gamma"] == 5 and cfg["label"] == "pdts__gamma=5"


def test_crashed_run_resumes_to_the_same_metrics_and_result(tmp_path, monkeypatch):
    from pdts.runs import RunDir

    assert _run(tmp_path / "full", "mpts") == 0
    original = RunDir.save_checkpoint
    calls = []

    def crash_after_second(self, state):
        original(self, state)
        calls.append(state["iteration"])
        if len(calls) == 2:
            raise KeyboardInterrupt("simulated crash")

    monkeypatch.setattr(RunDir, "save_checkpoint", crash_after_second)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path / "cut", "mpts")
    monkeypatch.setattr(RunDir, "save_checkpoint", original)
    assert calls == [10, 20]
    assert _run(tmp_path / "cut", "mpts", extra=["--resume"]) == 0
    full, cut = (RunDir(tmp_path / d / "mpts" / "seed0") for d in ("full", "cut"))
    assert cut.read_metrics() == full.read_metrics()
    a, b = full.read_result(), cut.read_result()
    assert b["resumes"] == 1
    assert {k: v for k, v in a.items() if k not in ("timing", "resumes")} == \
        {k: v for k, v in b.items() if k not in ("timing", "resumes")}


def test_extend_is_refused_for_a_benchmark_that_does_not_support_it(tmp_path, capsys):
    assert _run(tmp_path, "erm") == 0
    capsys.readouterr()
    assert _run(tmp_path, "erm", extra=["--set", "iterations=60", "--extend"]) == 2
    assert "sinusoid-v0 runs cannot be extended" in capsys.readouterr().err
    assert _result(tmp_path / "erm" / "seed0")["budget"] == 30
