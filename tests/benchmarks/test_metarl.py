"""Meta-RL benchmarks (MAML-TRPO + task samplers): presets, tiny runs through the CLI, resume,
grid and report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("mujoco")

import torch  # noqa: E402

from pdts.benchmarks.metarl_tasks import grid_tasks, risk_label, uniform_tasks  # noqa: E402
from pdts.benchmarks.registry import get_benchmark  # noqa: E402
from pdts.cli import main as cli_main  # noqa: E402
from pdts.errors import InputDataError, UnknownNameError  # noqa: E402
from pdts.metarl.episodes import Episodes  # noqa: E402
from pdts.runs import RunDir  # noqa: E402
from pdts.spaces import Box  # noqa: E402

TINY = ["iterations=4", "eval_every=2", "batch_size=3", "trajectories=2", "horizon=6",
        "hidden=[8]", "test_tasks=4", "test_trajectories=2", "validation_tasks=3",
        "validation_trajectories=2"]
METHODS = ["erm", "drm", "gdrm", "mpts", "pdts"]


def cli_args(method, out, bench="reacherpos", extra=(), preset="default"):
    args = ["run", bench, "--method", method, "--seed", "0", "--out", str(out), "--quiet",
            "--preset", preset]
    for item in TINY + list(extra):
        args += ["--set", item]
    return args


def test_presets_carry_the_authors_settings():
    bench = get_benchmark("reacherpos")
    paper = {m: bench.resolve(m, 0, preset="paper") for m in METHODS}
    assert paper["mpts"]["sampler"]["pool_size"] == 30
    assert paper["mpts"]["sampler"]["random_fraction"] == 0.5
    assert paper["pdts"]["sampler"]["pool_size"] == 1280
    assert paper["mpts"]["sampler"]["risk_learner"]["beta"] == 1e-4
    assert paper["mpts"]["warmup_iterations"] == 50 and paper["erm"]["warmup_iterations"] is None
    assert paper["gdrm"]["sampler"]["eta"] == 0.001 and paper["gdrm"]["risk_label"] == "return"
    assert paper["drm"]["sampler"]["alpha"] == 0.5
    assert all(c["validation_grid"] and c["validation_cvar"] == "trajectory"
               and c["validation_trajectories"] == 100 for c in paper.values())
    methods = bench.resolve("gdrm", 0, preset="paper-methods")
    assert methods["sampler"]["eta"] == 1.0 and methods["risk_label"] == "last_step"
    assert not methods["validation_grid"]
    default = {m: bench.resolve(m, 0) for m in METHODS}
    assert default["pdts"]["sampler"] == {} and default["pdts"]["warmup_fraction"] == 0.1
    assert default["erm"]["warmup_fraction"] == 0.0
    assert default["drm"]["sampler"] == {"alpha": 0.5}
    assert all(c["batch_size"] == 20 and c["trajectories"] == 20 and c["max_kl"] == 0.01
               and c["fast_lr"] == 0.1 and c["hidden"] == [64, 64] for c in default.values())
    assert get_benchmark("walker2dmassvel").resolve("erm", 0)["env_id"] == \
        "pdts/Walker2dMassVel-v0"


@pytest.mark.parametrize("key,value", [("iterations", 0), ("fast_lr", -1.0),
                                       ("ls_ratio", 1.0), ("risk_label", "median"),
                                       ("hidden", 64)])
def test_bad_values_are_rejected_before_anything_runs(key, value):
    with pytest.raises(InputDataError, match=key):
        get_benchmark("reacherpos").resolve("erm", 0, overrides={key: value})


def test_final_evals_beyond_the_budget_are_rejected_by_name():
    with pytest.raises(InputDataError, match="`final_evals` must be <= iterations; got 5 > 4"):
        get_benchmark("reacherpos").resolve("erm", 0,
                                            overrides={"iterations": 4, "final_evals": 5})


def test_final_evals_meta_test_after_each_of_the_last_iterations(tmp_path):
    assert cli_main(cli_args("erm", tmp_path / "dense", extra=["final_evals=2"])) == 0
    assert cli_main(cli_args("erm", tmp_path / "plain")) == 0
    dense = RunDir(tmp_path / "dense" / "erm" / "seed0").read_metrics()
    plain = RunDir(tmp_path / "plain" / "erm" / "seed0").read_metrics()
    assert [r["iteration"] for r in dense if r["kind"] == "eval"] == [0, 2, 3, 4]
    # evaluation does not touch the training streams: the same training, the same final test

    def untimed(records, kind):
        return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in records
                if r["kind"] == kind]

    assert untimed(dense, "train") == untimed(plain, "train")
    assert untimed(dense, "eval")[-1] == untimed(plain, "eval")[-1]


def test_unknown_env_is_named():
    with pytest.raises(UnknownNameError, match="env_id"):
        get_benchmark("reacherpos").resolve("erm", 0, overrides={"env_id": "Nope-v0"})


def test_risk_label_is_zscored_over_trajectories_then_averaged():
    k, t, n = 2, 3, 4
    mask = torch.ones(k, t, n, dtype=torch.float64)
    mask[1, 2:, 0] = 0  # ends after 2 steps: its last reward is at t = 1
    task_rewards = torch.arange(k * t * n, dtype=torch.float64).reshape(k, t, n) * mask
    rewards = task_rewards - 1.0
    episodes = Episodes(torch.zeros(k, t, n, 1), torch.zeros(k, t, n, 1), rewards * mask,
                        task_rewards, mask)
    last = task_rewards[:, -1, :].clone()
    last[1, 0] = task_rewards[1, 1, 0]
    y = -last
    z = (y - y.mean()) / y.std()
    np.testing.assert_allclose(risk_label(episodes), z.mean(1).numpy(), atol=1e-12)
    np.testing.assert_allclose(risk_label(episodes, "return"),
                               -(rewards * mask).sum(1).mean(1).numpy())
    with pytest.raises(InputDataError, match="risk_label"):
        risk_label(episodes, "mean")


def test_evaluation_task_sets_are_fixed_and_the_authors_grid_has_49_points():
    space = Box([-0.2, -0.2], [0.2, 0.2])
    np.testing.assert_array_equal(uniform_tasks(space, 5, 1), uniform_tasks(space, 5, 1))
    grid = grid_tasks(space, 40)
    assert grid.shape == (49, 2) and grid.min() == -0.2 and grid.max() == 0.2
    assert grid_tasks(Box([0.0], [2.0]), 40).shape == (40, 1)


def _result(run: Path) -> dict:
    return json.loads((run / "result.json").read_text())


@pytest.mark.parametrize("method", METHODS)
def test_every_method_runs_end_to_end(tmp_path, method):
    assert cli_main(cli_args(method, tmp_path)) == 0
    run = tmp_path / method / "seed0"
    result = _result(run)
    assert result["budget"] == 4 and result["final"]["iteration"] == 4
    assert len(result["final_per_task"]) == 4
    assert result["metadata"]["metric"] == {"name": "return", "higher_is_better": True,
                                            "split": "test"}
    assert result["metadata"]["axis_names"] == ["goal_x", "goal_y"]
    evaluated = 6 if method == "drm" else 3
    assert result["evaluations"] == 4 * evaluated  # warm-up tasks (MPTS, PDTS) count too
    assert result["extra"]["env_steps"] == 4 * evaluated * 2 * 2 * 6
    final = result["final"]
    for key in ("test_mean", "test_cvar0.5", "test_cvar0.9", "test_cvar0.95", "val_mean"):
        assert np.isfinite(final[key])
    assert final["test_cvar0.9"] <= final["test_mean"]
    records = RunDir(run).read_metrics()
    assert [r["iteration"] for r in records if r["kind"] == "eval"] == [0, 2, 4]
    assert [r["iteration"] for r in records if r["kind"] == "train"] == [1, 2, 3, 4]
    trained = np.asarray(result["metadata"]["histogram"]["counts"]).sum()
    assert trained == 4 * 3  # DRM trains on its worst half: 3 of 6


def test_paper_preset_runs_with_trajectory_cvar(tmp_path):
    extra = ["validation_trajectories=3", "warmup_iterations=2"]
    assert cli_main(cli_args("mpts", tmp_path, extra=extra, preset="paper")) == 0
    records = RunDir(tmp_path / "mpts" / "seed0").read_metrics()
    first = [r for r in records if r["kind"] == "eval"][0]
    assert {"val_mean", "val_cvar0.9", "test_cvar0.9"} <= set(first)


def test_locomotion_family_runs(tmp_path):
    assert cli_main(cli_args("pdts", tmp_path, bench="walker2dmassvel",
                             extra=["iterations=2", "warmup_iterations=1"])) == 0
    result = _result(tmp_path / "pdts" / "seed0")
    assert result["metadata"]["axis_names"] == ["m_scale", "velocity"]


def test_seeds_repeat(tmp_path):
    assert cli_main(cli_args("gdrm", tmp_path / "a")) == 0
    assert cli_main(cli_args("gdrm", tmp_path / "b")) == 0
    a, b = _result(tmp_path / "a" / "gdrm" / "seed0"), _result(tmp_path / "b" / "gdrm" / "seed0")
    assert a["final"] == b["final"] and a["final_per_task"] == b["final_per_task"]


def test_interrupted_run_resumes_to_the_same_result(tmp_path, crash_after_first_checkpoint):
    assert cli_main(cli_args("pdts", tmp_path / "full", extra=["warmup_iterations=1"])) == 0
    calls, restore = crash_after_first_checkpoint()
    with pytest.raises(KeyboardInterrupt):
        cli_main(cli_args("pdts", tmp_path / "cut", extra=["warmup_iterations=1"]))
    restore()
    assert calls == [2]
    assert cli_main(cli_args("pdts", tmp_path / "cut", extra=["warmup_iterations=1"])
                    + ["--resume"]) == 0
    a, b = _result(tmp_path / "full" / "pdts" / "seed0"), _result(tmp_path / "cut" / "pdts" /
                                                                   "seed0")
    assert b["resumes"] == 1 and a["evaluations"] == 4 * 3  # the warm-up iteration included
    assert {k: v for k, v in a.items() if k not in ("timing", "resumes")} == \
        {k: v for k, v in b.items() if k not in ("timing", "resumes")}

    def strip(run):
        return [{k: v for k, v in r.items() if k != "iteration_s"}
                for r in RunDir(run).read_metrics()]
    assert strip(tmp_path / "full" / "pdts" / "seed0") == strip(tmp_path / "cut" / "pdts" /
                                                                 "seed0")


def test_grid_and_report(tmp_path):
    grid = ["grid", "reacherpos", "--methods", "erm", "pdts", "--seeds", "0", "1", "--out",
            str(tmp_path), "--quiet", "--backend", "serial"]
    for item in TINY:
        grid += ["--set", item]
    assert cli_main(grid) == 0
    assert len(list(tmp_path.rglob("result.json"))) == 4
    assert cli_main(grid + ["--resume"]) == 0
    assert cli_main(["report", str(tmp_path), "--no-plots"]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "reacherpos-v0" in report and "pdts" in report
