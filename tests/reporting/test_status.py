"""`pdts status`: every started run below a directory, finished or not, read without locking."""

import json
import os
import shutil
import socket
import time

import pytest

from pdts.cli import main
from pdts.errors import InputDataError
from pdts.reporting.status import collect, render
from pdts.runs import RunDir

TINY = ["--set", "iterations=4", "eval_every=2", "test_tasks=10", "validation_tasks=5",
        "eval_points=10", "log_every=2"]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    assert main(["run", "sinusoid", "--method", "pdts", "--quiet", "--out", str(out), *TINY]) == 0
    return out / "pdts" / "seed0"


def test_each_state_progress_and_latest_evaluation(finished_run, tmp_path):
    root = tmp_path / "grid"
    shutil.copytree(finished_run, root / "pdts" / "seed0")
    shutil.copytree(finished_run, root / "pdts" / "seed1")  # stopped: result gone, cut after 2
    stopped = root / "pdts" / "seed1"
    (stopped / "result.json").unlink()
    lines = (stopped / "metrics.jsonl").read_text().splitlines()
    kept = [line for line in lines if json.loads(line)["iteration"] <= 2]
    (stopped / "metrics.jsonl").write_text("\n".join(kept) + '\n{"torn')  # a torn last line
    shutil.copytree(stopped, root / "erm" / "seed0")  # running: someone holds its lock
    (root / "bad" / "seed0").mkdir(parents=True)
    (root / "bad" / "seed0" / "config.json").write_text("{not json")
    with RunDir(root / "erm" / "seed0") as writer:
        writer.acquire()
        statuses = {str(s.path.relative_to(root)): s for s in collect(root)}
        table = render(root, list(statuses.values()))
    assert {k: s.state for k, s in statuses.items()} == {
        "bad/seed0": "damaged", "erm/seed0": "running", "pdts/seed0": "finished",
        "pdts/seed1": "stopped"}
    assert statuses["erm/seed0"].pid == os.getpid()
    assert f"| erm/seed0 | running (pid {os.getpid()}) | 2 / 4 (50 %) | 2 |" in table
    assert (statuses["pdts/seed1"].iteration, statuses["pdts/seed1"].budget) == (2, 4)
    assert (statuses["pdts/seed0"].iteration, statuses["pdts/seed0"].budget) == (4, 4)
    final = [json.loads(line) for line in (finished_run / "metrics.jsonl").read_text().splitlines()
             if json.loads(line)["kind"] == "eval"][-1]
    assert f"| pdts/seed0 | finished | 4 / 4 (100 %) | 4 | {final['test_mean']:.4g} | " in table
    assert "| pdts/seed1 | stopped | 2 / 4 (50 %) | 2 |" in table
    assert "4 run(s): 1 finished, 1 running, 1 stopped (continue those with --resume), 1 damaged" \
        in table


def test_a_run_last_written_on_another_machine_says_which_and_how_fresh(finished_run, tmp_path):
    root = tmp_path / "grid"
    shutil.copytree(finished_run, root / "pdts" / "seed0")
    run_dir = root / "pdts" / "seed0"
    (run_dir / "result.json").unlink()  # unfinished
    (run_dir / ".lock").write_text("4242 worker-7\n")  # its writer was on another machine
    old = time.time() - 600
    os.utime(run_dir / "metrics.jsonl", (old, old))
    (status,) = collect(root)
    assert (status.state, status.pid, status.host) == ("elsewhere", 4242, "worker-7")
    assert 590 < status.idle_s < 700
    table = render(root, [status])
    assert "| pdts/seed0 | on worker-7 (pid 4242, last record 10 min ago) | 4 / 4 (100 %) |" in table
    assert "1 last written on another machine" in table
    # the same lock file naming this machine: a dead local writer, so stopped
    (run_dir / ".lock").write_text(f"4242 {socket.gethostname()}\n")
    assert collect(root)[0].state == "stopped"


def test_curves_list_every_evaluation(finished_run):
    root = finished_run.parent.parent
    text = render(root, collect(root), curves=True)
    evals = [json.loads(line) for line in (finished_run / "metrics.jsonl").read_text().splitlines()
             if json.loads(line)["kind"] == "eval"]
    assert "### pdts/seed0" in text
    for e in evals:
        assert f"| {e['iteration']} | {e['test_mean']:.4g} | {e['test_cvar0.9']:.4g} |" in text


def test_the_budget_of_an_unfinished_run_comes_from_its_benchmark(tmp_path):
    pytest.importorskip("gymnasium")
    from pdts.benchmarks.registry import get_benchmark

    config = get_benchmark("pusher").resolve("erm", 0, overrides={"total_steps": 5000})
    run = RunDir(tmp_path / "erm" / "seed0")
    run.start(config, resume=False)
    run.log({"iteration": 1000, "kind": "train"})
    run.close()
    (status,) = collect(tmp_path)
    assert (status.state, status.iteration, status.budget) == ("stopped", 1000, 5000)
    assert "| erm/seed0 | stopped | 1000 / 5000 (20 %) | - |" in render(tmp_path, [status])


def test_a_missing_directory_is_one_clear_error(tmp_path, capsys):
    with pytest.raises(InputDataError, match="`dir` must be an existing directory of runs"):
        collect(tmp_path / "nowhere")
    assert main(["status", str(tmp_path / "nowhere")]) == 2
    assert "`dir` must be an existing directory" in capsys.readouterr().err


def test_every_benchmark_names_a_budget_field_its_config_has():
    pytest.importorskip("gymnasium")
    from pdts.benchmarks.registry import available_benchmarks, get_benchmark

    for name in available_benchmarks():
        bench = get_benchmark(name)
        value = bench.resolve("erm", 0).get(bench.budget_field)
        assert isinstance(value, int) and value > 0, (name, bench.budget_field, value)
