"""The benchmark scripts are where the results pages' commands live: each shell script must parse
and name every step it runs in its usage header (so a reader of the header finds them all);
each Python script must import and show its help; the diagnostics run on tiny budgets."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "benchmarks"
SCRIPTS = sorted(ROOT.glob("*.sh"))
STEP = re.compile(r"^    ([a-z0-9][a-z0-9|+-]*)\)", re.M)


@pytest.mark.parametrize("script", SCRIPTS, ids=[s.name for s in SCRIPTS])
def test_script_parses_and_its_header_names_every_step(script):
    subprocess.run(["bash", "-n", str(script)], check=True)
    text = script.read_text()
    header = text.split("set -euo pipefail", 1)[0]
    named = set(re.findall(r"[a-z0-9][a-z0-9+-]*", header))
    steps = {name for group in STEP.findall(text) for name in group.split("|")}
    assert steps, f"{script.name}: no steps found"
    assert not steps - named, f"{script.name}: steps missing from the usage header"


def test_steps_are_found_in_a_known_script():
    steps = {n for g in STEP.findall((ROOT / "dr.sh").read_text()) for n in g.split("|")}
    assert {"lunar", "pusher-erm", "ergo-erm", "ergo-learn", "ergo-learn-defaults",
            "pusher-erm-long", "report", "export"} <= steps


PY_SCRIPTS = sorted(ROOT.glob("*.py"))


@pytest.mark.parametrize("script", PY_SCRIPTS, ids=[s.name for s in PY_SCRIPTS])
def test_python_script_imports_and_shows_its_help(script):
    proc = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout


def test_fixed_task_curve_and_policy_returns_run_on_tiny_budgets(tmp_path):
    pytest.importorskip("stable_baselines3")
    from pdts.cli import main as cli_main

    out = tmp_path / "curve.json"
    args = [sys.executable, str(ROOT / "td3_fixed_task.py"), "--steps", "200", "--net", "8,8",
            "--learning-starts", "100", "--eval-every", "100", "--eval-episodes", "1",
            "--env-id", "pdts/PusherDR-v0", "--out", str(out)]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    curve = json.loads(out.read_text())["curve"]
    assert [r["steps"] for r in curve] == [0, 100, 200] and "success" in curve[0]
    ranged = tmp_path / "ranged.json"
    proc = subprocess.run(args[:-1] + [str(ranged), "--env-id", "pdts/LunarLanderDR-v0",
                                       "--task-range", "8", "20", "--n-envs", "2"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    ranged_run = json.loads(ranged.read_text())
    assert ranged_run["args"]["task_range"] == [8.0, 20.0] and ranged_run["args"]["n_envs"] == 2
    assert [r["steps"] for r in ranged_run["curve"]] == [0, 100, 200]
    bad = subprocess.run(args[:-1] + [str(ranged), "--task-range", "20", "8"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert bad.returncode == 2 and "--task-range must be LOW <= HIGH" in bad.stderr

    tiny = ["total_steps=200", "eval_every_steps=200", "n_envs=2", "td3.learning_starts=50",
            "td3.net_arch=[8,8]", "validation_tasks=2", "eval_episodes=1", "eval_parallel=2",
            "max_episode_steps=30", "ood_eval=false"]
    run_args = ["run", "lunarlander", "--method", "erm", "--out", str(tmp_path), "--quiet"]
    assert cli_main(run_args + [x for item in tiny for x in ("--set", item)]) == 0
    proc = subprocess.run([sys.executable, str(ROOT / "policy_returns.py"),
                           str(tmp_path / "erm" / "seed0"), "--tasks", "13", "4",
                           "--episodes", "2"], capture_output=True, text=True, timeout=300,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert "task [13.]: mean" in proc.stdout and "task [4.]: mean" in proc.stdout


def test_lunar_physics_finds_the_unlandable_powers(tmp_path):
    """dr.md's claim that the low end of the training range cannot be landed rests on this
    script: full throttle loses to gravity at power 4 and wins at 13, where gymnasium's own
    heuristic lands."""
    pytest.importorskip("Box2D")
    out = tmp_path / "physics.json"
    proc = subprocess.run([sys.executable, str(ROOT / "lunar_physics.py"), "--powers", "4", "13",
                           "--episodes", "2", "--json", str(out)], capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    low, reference = json.loads(out.read_text())["rows"]
    assert low["thrust_to_weight"] < 1 < reference["thrust_to_weight"]
    assert low["full_throttle_dvy"] < 0 < reference["full_throttle_dvy"]
    assert low["heuristic_mean"] < 0 < 200 < reference["heuristic_mean"]


def _script(name):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_task_signal_predictors_leave_each_task_out():
    import numpy as np

    signal = _script("task_signal")
    rng = np.random.default_rng(0)
    u, y = rng.random((30, 2)), rng.normal(size=30)
    x = np.column_stack([np.ones(30), u])
    refit = [x[i] @ np.linalg.lstsq(np.delete(x, i, 0), np.delete(y, i), rcond=None)[0]
             for i in range(30)]
    np.testing.assert_allclose(signal.loo_linear(u, y), refit, atol=1e-10)
    line = np.array([[0.0], [1.0], [2.0], [10.0]])
    np.testing.assert_allclose(signal.loo_knn(line, np.array([1.0, 2.0, 3.0, 4.0]), 1),
                               [2.0, 1.0, 2.0, 3.0])  # ties go to the lower index


def test_task_signal_reads_a_committed_tree(capsys):
    tree = ROOT.parent / "docs" / "results" / "runs" / "dr-lunar-landable-n1"
    assert _script("task_signal").main([str(tree)]) == 0
    out = capsys.readouterr().out
    assert "| erm/seed0 | 300000 | 100 |" in out and "| pdts/seed0 | 300000 | 100 |" in out
    assert _script("task_signal").main([str(tree), "--k", "0"]) == 2


def test_risk_replay_drift_splits_the_sequence_and_bins_the_first_coordinate():
    import numpy as np

    drift = _script("risk_replay").drift
    rng = np.random.default_rng(0)
    tasks = rng.uniform(8, 20, size=(90, 2))
    risks = np.where(np.arange(90) < 45, tasks[:, 0], -tasks[:, 0]) + rng.normal(0, 0.1, 90)
    seq = [(tasks[i:i + 10], risks[i:i + 10]) for i in range(0, 90, 10)]  # batches of 10
    rows = drift(seq, 2, 8.0, 20.0)
    assert [r["n"] for r in rows] == [45, 45]
    assert rows[0]["pearson"] > 0.99 and rows[1]["pearson"] < -0.99  # the landscape turns over
    for half, row in zip((slice(0, 45), slice(45, 90)), rows):
        t, r = tasks[half, 0], risks[half]
        for j, (lo, hi) in enumerate([(8, 12), (12, 16), (16, 20.1)]):
            inside = (t >= lo) & (t < hi)
            assert row["thirds"][j] == pytest.approx(r[inside].mean())


def test_risk_replay_feeds_a_run_s_recorded_batches_to_fresh_samplers(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    import numpy as np

    from pdts.cli import main as cli_main
    from pdts.reporting import load_runs

    tiny = ["total_steps=600", "eval_every_steps=600", "log_every_steps=150", "n_envs=3",
            "td3.learning_starts=100", "td3.net_arch=[8,8]", "td3.batch_size=16",
            "validation_tasks=2", "eval_episodes=1", "eval_parallel=2", "max_episode_steps=10",
            "batch_size=4", "ood_eval=false"]
    args = ["run", "lunarlander", "--method", "erm", "--out", str(tmp_path), "--quiet"]
    assert cli_main(args + [x for item in tiny for x in ("--set", item)]) == 0
    replay = _script("risk_replay")
    seq = replay.sequence(load_runs(tmp_path)[0].metrics)
    assert len(seq) > 3 and all(len(t) == len(r) == 4 for t, r in seq)
    cut = replay.rebatch(seq, 6)
    np.testing.assert_array_equal(np.concatenate([r for _, r in cut]),
                                  np.concatenate([r for _, r in seq]))
    assert [len(r) for _, r in cut[:-1]] == [6] * (len(cut) - 1)
    capsys.readouterr()
    assert replay.main([str(tmp_path), "--rebatch", "8",
                        "--variant", 'rf=pdts:{"risk_model": "random_features"}']) == 0
    out = capsys.readouterr().out
    assert f"| erm/seed0 | rf | {len(replay.rebatch(seq, 8))} | " in out
    assert replay.main([str(tmp_path), "--rebatch", "1"]) == 2
    capsys.readouterr()
    assert replay.main([str(tmp_path), "--drift", "2"]) == 0
    out = capsys.readouterr().out
    assert "| erm/seed0 | 1 of 2 |" in out and "| erm/seed0 | 2 of 2 |" in out
    assert replay.main([str(tmp_path), "--drift", "0"]) == 2
    (tmp_path / "empty").mkdir()
    assert replay.main([str(tmp_path / "empty")]) == 2  # no DR run there
    (tmp_path / "erm" / "seed0" / "result.json").unlink()  # as if still running
    assert replay.main([str(tmp_path)]) == 2
    assert replay.main([str(tmp_path), "--unfinished", "--rebatch", "8"]) == 0


def test_landscape_trace_counts_the_evaluations_at_each_mark():
    args = [sys.executable, str(ROOT / "landscape_trace.py"), "cliff", "--batch-size", "8",
            "--budget", "5", "--quantile", "0.03"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    rows = [line.split("|")[1:-1] for line in proc.stdout.splitlines()
            if re.match(r"^\| \d", line)]
    assert [(int(r[0]), int(r[1])) for r in rows] == [(1, 8), (2, 16), (4, 32), (5, 40)]
    hard = [int(r[2]) for r in rows]
    assert hard == sorted(hard) and hard[-1] <= 40  # a running count
    assert rows[0][3].strip().startswith("[")  # PDTS's random-feature model has a kernel
    erm = subprocess.run(args + ["--method", "erm"], capture_output=True, text=True,
                         timeout=300, check=False)
    assert erm.returncode == 0 and "| 5 | 40 |" in erm.stdout and "| - | - | - | - |" in erm.stdout
    bad = subprocess.run(args[:-1] + ["1.5"], capture_output=True, text=True, timeout=120,
                         check=False)
    assert bad.returncode == 2 and "--quantile must be in (0, 1); got 1.5" in bad.stderr
