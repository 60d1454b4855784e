"""DR benchmarks (TD3 + task samplers): configs, tiny end-to-end runs through the CLI, resume."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pdts.benchmarks.registry import get_benchmark
from pdts.cli import main as cli_main
from pdts.runs import RunDir

ROOT = Path(__file__).resolve().parents[2]
TINY = ["total_steps=600", "eval_every_steps=300", "log_every_steps=150", "n_envs=3",
        "td3.learning_starts=100", "td3.net_arch=[16,16]", "td3.batch_size=32",
        "validation_tasks=5", "eval_episodes=1", "eval_parallel=5", "max_episode_steps=40",
        "batch_size=4"]
RESULT_KEYS = {"benchmark", "method", "label", "seed", "final", "final_test_per_task",
               "higher_is_better", "env_steps_total", "env_steps_trained", "timing", "selected"}
EVAL_KEYS = {"iteration", "kind", "env_steps_total", "env_steps_trained", "test_mean",
             "test_cvar0.5", "test_cvar0.7", "test_cvar0.9"}


def cli_args(method: str, out: Path, extra: list[str] = ()) -> list[str]:
    args = ["run", "lunarlander", "--method", method, "--seed", "0", "--out", str(out), "--quiet"]
    for item in TINY + list(extra):
        args += ["--set", item]
    return args


def check_run(run: Path, method: str, total: int = 600) -> dict:
    result = json.loads((run / "result.json").read_text())
    assert RESULT_KEYS <= set(result)
    assert result["method"] == method and result["label"] == method
    assert result["higher_is_better"] is True and result["selected"] is None
    assert len(result["final_test_per_task"]) == 5
    assert result["env_steps_trained"] >= total
    assert result["env_steps_total"] >= result["env_steps_trained"]
    assert EVAL_KEYS <= set(result["final"])
    assert len(result["ood"]["main_engine_power"]) == 23 == len(result["ood"]["mean_return"])
    records = RunDir(run).read_metrics()
    iterations = [r["iteration"] for r in records]
    assert iterations == sorted(iterations) and all(isinstance(i, int) for i in iterations)
    evals = [r for r in records if r["kind"] == "eval"]
    assert evals[0]["iteration"] == 0 and evals[-1] == result["final"]
    assert all(EVAL_KEYS <= set(r) for r in evals)
    assert len({r["iteration"] for r in evals}) == len(evals)
    trains = [r for r in records if r["kind"] == "train"]
    assert trains and all("evaluations" in r and "episode_return" in r for r in trains)
    return result


def test_configs_follow_the_authors_dr_settings():
    lunar = get_benchmark("lunarlander")
    assert lunar.resolve("erm", 0)["env_id"] == "pdts/LunarLanderDR-v0"
    paper = lunar.resolve("pdts", 0, preset="paper")
    assert paper["env_id"] == "pdts/LunarLanderDR-authors-v0"
    assert paper["td3"]["gradient_steps"] == 10
    assert paper["sampler"]["gamma"] == 8.0 and paper["sampler"]["pool_ratio"] == 64.0
    assert paper["sampler"]["objective"] == "min" and paper["batch_size"] == 100
    assert paper["warmup_fraction"] == 0.1 and paper["total_steps"] == 2_000_000
    assert paper["sampler"]["risk_learner"]["lr"] == 5e-3
    td3 = lunar.resolve("erm", 0)["td3"]
    assert td3["net_arch"] == [256, 256] and td3["learning_rate"] == 3e-4
    assert td3["batch_size"] == 256 and td3["policy_delay"] == 2
    assert lunar.resolve("gdrm", 0, preset="paper")["sampler"]["eta"] == 0.01
    assert lunar.resolve("drm", 0)["batch_size"] == 10
    pusher, ergo = get_benchmark("pusher"), get_benchmark("ergoreacher")
    assert pusher.resolve("mpts", 0)["sampler"]["pool_ratio"] == 5.0
    assert ergo.resolve("mpts", 0)["sampler"]["pool_ratio"] == 25.0
    assert lunar.resolve("mpts", 0)["sampler"]["random_fraction"] == 0.5
    assert pusher.resolve("pdts", 0)["sampler"]["gamma"] == 0.05
    assert ergo.resolve("pdts", 0)["eval_every_steps"] == 25_000
    assert lunar.resolve("pdts", 0)["eval_every_steps"] == 50_000
    assert not pusher.resolve("erm", 0)["ood_eval"]


def test_cli_subprocess_run_writes_the_documented_result(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run([sys.executable, "-m", "pdts", *cli_args("pdts", tmp_path)],
                          capture_output=True, text=True, timeout=120, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    result = check_run(tmp_path / "pdts" / "seed0", "pdts")
    assert result["env_steps_total"] == result["env_steps_trained"]
    records = RunDir(tmp_path / "pdts" / "seed0").read_metrics()
    assert any("pearson" in r for r in records if r["kind"] == "train")


@pytest.mark.parametrize("method", ["erm", "drm", "gdrm", "mpts"])
def test_every_method_runs_end_to_end(tmp_path, method):
    assert cli_main(cli_args(method, tmp_path)) == 0
    result = check_run(tmp_path / method / "seed0", method)
    if method == "drm":  # interacts about twice as much as it trains on
        assert result["env_steps_total"] > 1.5 * result["env_steps_trained"]


def _iterations(run: RunDir, kind: str) -> list[int]:
    return [r["iteration"] for r in run.read_metrics() if r["kind"] == kind]


def test_interrupted_run_resumes_to_the_same_budget(tmp_path, monkeypatch):
    extra = ["ood_eval=false", "eval_every_steps=150"]
    assert cli_main(cli_args("erm", tmp_path / "full", extra)) == 0
    full = RunDir(tmp_path / "full" / "erm" / "seed0")

    original = RunDir.save_checkpoint
    calls = []

    def crash_after_first(self, state):
        original(self, state)
        calls.append(state["iteration"])
        raise KeyboardInterrupt("simulated crash after the first checkpoint")

    monkeypatch.setattr(RunDir, "save_checkpoint", crash_after_first)
    with pytest.raises(KeyboardInterrupt):
        cli_main(cli_args("erm", tmp_path / "cut", extra))
    monkeypatch.setattr(RunDir, "save_checkpoint", original)
    cut = RunDir(tmp_path / "cut" / "erm" / "seed0")
    assert calls == [150] and not cut.finished
    assert cli_main(cli_args("erm", tmp_path / "cut", extra) + ["--resume"]) == 0
    result = cut.read_result()
    assert result["env_steps_total"] == result["env_steps_trained"] == 600
    assert result["timing"]["resumes"] == 1
    assert _iterations(cut, "eval") == _iterations(full, "eval") == [0, 150, 300, 450, 600]
    assert _iterations(cut, "train") == _iterations(full, "train")


def test_drm_run_killed_between_checkpoints_resumes_with_a_clean_stream(tmp_path, monkeypatch):
    extra = ["ood_eval=false", "eval_every_steps=150", "log_every_steps=60"]
    original_log = RunDir.log
    seen = []

    def crash_on_third_eval(self, record):
        original_log(self, record)  # train records after the checkpoint are on disk
        seen.append(record)
        if sum(r["kind"] == "eval" for r in seen) == 3:
            raise KeyboardInterrupt("simulated kill")

    monkeypatch.setattr(RunDir, "log", crash_on_third_eval)
    with pytest.raises(KeyboardInterrupt):
        cli_main(cli_args("drm", tmp_path, extra))
    monkeypatch.setattr(RunDir, "log", original_log)
    run = RunDir(tmp_path / "drm" / "seed0")
    checkpoint_at = run.load_checkpoint()["iteration"]
    assert 0 < checkpoint_at < max(r["iteration"] for r in run.read_metrics())
    assert cli_main(cli_args("drm", tmp_path, extra) + ["--resume"]) == 0
    result = run.read_result()
    assert result["env_steps_trained"] >= 600 and result["timing"]["resumes"] == 1
    records = run.read_metrics()
    iterations = [r["iteration"] for r in records]
    assert iterations == sorted(iterations)
    evals = _iterations(run, "eval")
    assert evals[0] == 0 and len(set(evals)) == len(evals) and evals[-1] >= 600
    assert checkpoint_at in evals and result["final"]["iteration"] == evals[-1]


def test_example_script_runs(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "sb3_td3_pdts.py"),
                           "--steps", "300"], capture_output=True, text=True, timeout=120,
                          env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "CVaR_0.9" in proc.stdout
