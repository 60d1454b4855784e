"""DR benchmarks (TD3 + task samplers): configs, tiny end-to-end runs through the CLI, resume."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

from pdts.benchmarks.dr import DRExperiment, make_dr_env  # noqa: E402
from pdts.benchmarks.registry import get_benchmark  # noqa: E402
from pdts.cli import main as cli_main  # noqa: E402
from pdts.errors import InputDataError  # noqa: E402
from pdts.runs import RunDir  # noqa: E402
from pdts.samplers import available_samplers, make_sampler, method_info  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TINY = ["total_steps=600", "eval_every_steps=300", "log_every_steps=150", "n_envs=3",
        "td3.learning_starts=100", "td3.net_arch=[16,16]", "td3.batch_size=32",
        "validation_tasks=5", "eval_episodes=1", "eval_parallel=5", "max_episode_steps=40",
        "batch_size=4"]
RESULT_KEYS = {"benchmark", "method", "label", "seed", "preset", "final", "final_per_task",
               "selected", "evaluations", "budget", "timing", "metadata", "extra"}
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
    meta = result["metadata"]
    assert meta["metric"]["higher_is_better"] is True and result["selected"] is None
    assert meta["budget_unit"] == "env steps" and meta["axis_names"] == ["main_engine_power"]
    assert len(result["final_per_task"]) == 5 and result["budget"] == total
    extra = result["extra"]
    assert extra["env_steps_trained"] >= total
    assert extra["env_steps_total"] >= extra["env_steps_trained"]
    assert EVAL_KEYS <= set(result["final"])
    assert len(meta["ood"]["values"]) == 23 == len(meta["ood"]["per_value"])
    assert meta["ood"]["training_range"] == [4.0, 20.0]
    records = RunDir(run).read_metrics()
    iterations = [r["iteration"] for r in records]
    assert iterations == sorted(iterations) and all(isinstance(i, int) for i in iterations)
    evals = [r for r in records if r["kind"] == "eval"]
    assert evals[0]["iteration"] == 0 and evals[-1] == result["final"]
    assert all(EVAL_KEYS <= set(r) for r in evals)
    assert len({r["iteration"] for r in evals}) == len(evals)
    trains = [r for r in records if r["kind"] == "train"]
    assert trains and all("evaluations" in r and "episode_return" in r for r in trains)
    assert meta["pearson"] == any("pearson" in r for r in trains)
    return result


@pytest.mark.parametrize("preset", ["default", "paper-methods", "paper"])
def test_risk_model_methods_get_large_batches_and_a_warm_up(preset):
    for name in ("lunarlander", "pusher", "ergoreacher"):
        bench = get_benchmark(name)
        for method in available_samplers():
            config = bench.resolve(method, 0, preset=preset)
            risk = method_info(method).trains_risk_model
            assert config["batch_size"] == (100 if risk else 10)
            assert (config["warmup_fraction"] > 0) == risk


def _experiment(bench, method, preset, **overrides):
    config = bench.resolve(method, 0, preset=preset, overrides={
        "n_envs": 2, "validation_tasks": 2, "td3.net_arch": [8], **overrides})
    return DRExperiment(bench.config_class.from_dict(config))


def test_paper_preset_runs_the_authors_env_and_update_rate():
    lunar = get_benchmark("lunarlander")
    rates = {}
    for preset in ("paper-methods", "paper"):
        config = lunar.resolve("erm", 0, preset=preset)
        env = make_dr_env(config["env_id"])
        assert env.unwrapped.side_engine_power == (6.0 if preset == "paper" else 0.6)
        env.close()
        exp = _experiment(lunar, "erm", preset, n_envs=config["n_envs"])
        rates[preset] = exp.callback.updates_per_transition
        exp.close()
    assert rates == {"paper-methods": 0.1, "paper": 1.0}  # per 10 transitions: 1 vs 10


def test_fused_adam_reaches_every_optimizer_and_old_runs_read_as_unfused(tmp_path):
    lunar = get_benchmark("lunarlander")
    for fused in (False, True):
        exp = _experiment(lunar, "erm", "default", **{"td3.fused_adam": fused})
        policy = exp.model.policy
        for optimizer in (policy.actor.optimizer, policy.critic.optimizer):
            assert bool(optimizer.defaults.get("fused")) is fused
            assert bool(optimizer.defaults.get("foreach")) is not fused  # unfused: foreach
        exp.close()
    # a run stored before the setting existed is the unfused run, so --resume still skips it
    config = lunar.resolve("erm", 0)
    stored = json.loads(json.dumps(config))
    del stored["td3"]["fused_adam"]
    assert lunar.config_class.upgrade(stored) == config


def _tiny_td3_run(method, change):
    """Parameters and first actions after 250 steps of a small one-env DR run, with
    `change(policy)` applied before training."""
    exp = _experiment(get_benchmark("lunarlander"), method, "default", n_envs=1, **{
        "td3.learning_starts": 50, "td3.batch_size": 16, "td3.net_arch": [16, 16]})
    change(exp.model.policy)
    exp.model.learn(250, callback=exp.callback)
    assert exp.callback.gradient_updates >= 150
    out = ([p.detach().clone() for p in exp.model.policy.parameters()],
           exp.model.replay_buffer.actions[:250].copy())
    exp.close()
    return out


def _same_run(a, b):
    return all(torch.equal(x, y) for x, y in zip(a[0], b[0])) and (a[1] == b[1]).all()


def test_foreach_adam_trains_bitwise_as_the_per_parameter_loop():
    """The unfused runs' Adam is torch's `foreach` form, not its default loop over parameters,
    on the promise that it is the same arithmetic: the runs in docs/ were made with both."""
    def adam(foreach):
        def change(policy):
            for optimizer in (policy.actor.optimizer, policy.critic.optimizer):
                for group in optimizer.param_groups:
                    group["foreach"] = foreach
        return change
    assert _same_run(_tiny_td3_run("erm", adam(True)), _tiny_td3_run("erm", adam(False)))


def test_the_fast_mode_policy_trains_bitwise_as_sb3s_mlp_policy():
    """The DR runs' TD3 policy writes the training-mode flags itself, on the promise that
    nothing else changes: runs in docs/ were made with SB3's own policy and with this one."""
    import types

    from stable_baselines3.td3.policies import TD3Policy

    from pdts.integrations.sb3 import FastModeTD3Policy

    def check(policy):
        assert isinstance(policy, FastModeTD3Policy)

    def sb3s_own(policy):  # SB3's method on the same object
        policy.set_training_mode = types.MethodType(TD3Policy.set_training_mode, policy)

    assert _same_run(_tiny_td3_run("pdts", check), _tiny_td3_run("pdts", sb3s_own))


def test_random_warmup_steps_are_sb3s_uniform_exploration_and_old_runs_read_as_none(tmp_path):
    lunar = get_benchmark("lunarlander")
    first_actions = {}
    for steps in (0, 50):
        exp = _experiment(lunar, "erm", "default", **{"td3.random_warmup_steps": steps})
        assert exp.model.learning_starts == steps  # SB3 acts uniformly below it
        exp.model.learn(20, callback=exp.callback)
        first_actions[steps] = exp.model.replay_buffer.actions[:20].copy()
        exp.close()
    # policy + noise 0.1 from a fresh actor keeps every action near the actor's output; uniform
    # actions fill [-1, 1]
    spread = {k: float(v[..., 0].max() - v[..., 0].min()) for k, v in first_actions.items()}
    assert spread[50] > 1.0 > spread[0]
    config = lunar.resolve("erm", 0)
    stored = json.loads(json.dumps(config))
    del stored["td3"]["random_warmup_steps"]
    assert lunar.config_class.upgrade(stored) == config


def test_each_training_sub_env_explores_with_its_own_noise_draw():
    """SB3 wraps the benchmark's NormalActionNoise in a VectorizedActionNoise when learning
    starts on several envs, so sub-envs do not share one noise vector (dr.md relies on it)."""
    from stable_baselines3.common.noise import VectorizedActionNoise

    lunar = get_benchmark("lunarlander")
    exp = _experiment(lunar, "erm", "default", n_envs=3)
    exp.model.learn(6, callback=exp.callback)
    noise = exp.model.action_noise
    assert isinstance(noise, VectorizedActionNoise) and noise.n_envs == 3
    assert len({tuple(row) for row in noise()}) == 3
    exp.close()


def test_default_preset_builds_samplers_with_library_defaults():
    pusher = get_benchmark("pusher")
    for method in ("pdts", "mpts"):
        default = _experiment(pusher, method, "default")
        authors = _experiment(pusher, method, "paper-methods")
        own = make_sampler(method, default.space, batch_size=100, seed=0)
        assert default.callback.sampler.pool_size == own.pool_size
        if method == "mpts":  # the authors' Pusher pool is 5 B, the library's 2 B
            assert authors.callback.sampler.pool_size != own.pool_size
        default.close()
        authors.close()


def test_evaluation_reports_the_success_fraction_of_envs_that_define_success():
    pusher = _experiment(get_benchmark("pusher"), "erm", "default", eval_episodes=2,
                         eval_parallel=4)
    assert 0.0 <= pusher.evaluate().extra["test_success"] <= 1.0  # the goal disc, 0.15 m
    fractions = []
    for radius in (0.0, 10.0):  # never, always on the goal
        for env in pusher._eval_pools["val"]:
            env.unwrapped._goal_radius = radius
        fractions.append(pusher.evaluate().extra["test_success"])
    assert fractions == [0.0, 1.0]
    pusher.close()
    lunar = _experiment(get_benchmark("lunarlander"), "erm", "default", eval_episodes=1,
                        max_episode_steps=20)
    assert "test_success" not in lunar.evaluate().extra  # LunarLander defines no success
    lunar.close()


@pytest.mark.parametrize("key, value", [
    ("td3.gamma", 1.5), ("n_envs", 0), ("budget_counts", "all"), ("warmup_fraction", 1),
    ("vec_env", "fork"), ("max_episode_steps", 0), ("total_steps", 2.5), ("td3.net_arch", 64),
])
def test_bad_values_are_rejected_before_anything_runs(key, value):
    with pytest.raises(InputDataError, match=f"`{key}`"):
        get_benchmark("lunarlander").resolve("erm", 0, overrides={key: value})


def test_cli_subprocess_run_writes_the_documented_result(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run([sys.executable, "-m", "pdts", *cli_args("pdts", tmp_path)],
                          capture_output=True, text=True, timeout=120, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    result = check_run(tmp_path / "pdts" / "seed0", "pdts")
    assert result["extra"]["env_steps_total"] == result["extra"]["env_steps_trained"]
    records = RunDir(tmp_path / "pdts" / "seed0").read_metrics()
    assert any("pearson" in r for r in records if r["kind"] == "train")
    trains = [r for r in records if r["kind"] == "train"]
    batches = [b for r in trains for b in r.get("batches", [])]
    # the whole sequence the sampler saw, each batch once, in order, as the sampler counted it
    assert [b["batch"] for b in batches] == list(range(len(batches)))
    # completed batches only: the last one handed out may still be open at the end
    done = sum(len(b["returns"]) for b in batches)
    assert done == 4 * len(batches) > 0 and done <= min(trains[-1]["evaluations"],
                                                        trains[-1]["episodes"])
    low, high = get_benchmark("lunarlander").task_space(None).low, \
        get_benchmark("lunarlander").task_space(None).high
    for b in batches:
        assert len(b["tasks"]) == len(b["returns"]) == len(b["lengths"]) == len(b["weights"])
        assert all(low[0] <= t[0] <= high[0] for t in b["tasks"]) and min(b["lengths"]) > 0


@pytest.mark.parametrize("method", ["erm", "drm", "gdrm", "mpts"])
def test_every_method_runs_end_to_end(tmp_path, method):
    assert cli_main(cli_args(method, tmp_path)) == 0
    result = check_run(tmp_path / method / "seed0", method)
    if method == "drm":  # interacts about twice as much as it trains on
        assert result["extra"]["env_steps_total"] > 1.5 * result["extra"]["env_steps_trained"]


def _iterations(run: RunDir, kind: str) -> list[int]:
    return [r["iteration"] for r in run.read_metrics() if r["kind"] == kind]


def test_interrupted_run_resumes_to_the_same_budget(tmp_path, crash_after_first_checkpoint):
    extra = ["ood_eval=false", "eval_every_steps=150"]
    assert cli_main(cli_args("erm", tmp_path / "full", extra)) == 0
    full = RunDir(tmp_path / "full" / "erm" / "seed0")

    calls, restore = crash_after_first_checkpoint()
    with pytest.raises(KeyboardInterrupt):
        cli_main(cli_args("erm", tmp_path / "cut", extra))
    restore()
    cut = RunDir(tmp_path / "cut" / "erm" / "seed0")
    assert calls == [150] and not cut.finished
    assert cli_main(cli_args("erm", tmp_path / "cut", extra) + ["--resume"]) == 0
    result = cut.read_result()
    assert result["extra"]["env_steps_total"] == result["extra"]["env_steps_trained"] == 600
    assert result["resumes"] == 1
    assert _iterations(cut, "eval") == _iterations(full, "eval") == [0, 150, 300, 450, 600]
    assert _iterations(cut, "train") == _iterations(full, "train")


def _run_killed_at_third_eval(monkeypatch, args: list[str]) -> None:
    """Run `pdts` with `args`, killed right after its third evaluation record is written (the
    records before it, train records after the last checkpoint included, are on disk)."""
    original_log = RunDir.log
    seen = []

    def crash_on_third_eval(self, record):
        original_log(self, record)
        seen.append(record)
        if sum(r["kind"] == "eval" for r in seen) == 3:
            raise KeyboardInterrupt("simulated kill")

    monkeypatch.setattr(RunDir, "log", crash_on_third_eval)
    with pytest.raises(KeyboardInterrupt):
        cli_main(args)
    monkeypatch.setattr(RunDir, "log", original_log)


def test_drm_run_killed_between_checkpoints_resumes_with_a_clean_stream(tmp_path, monkeypatch):
    extra = ["ood_eval=false", "eval_every_steps=150", "log_every_steps=60"]
    _run_killed_at_third_eval(monkeypatch, cli_args("drm", tmp_path, extra))
    run = RunDir(tmp_path / "drm" / "seed0")
    checkpoint_at = run.load_checkpoint()["iteration"]
    assert 0 < checkpoint_at < max(r["iteration"] for r in run.read_metrics())
    assert cli_main(cli_args("drm", tmp_path, extra) + ["--resume"]) == 0
    result = run.read_result()
    assert result["extra"]["env_steps_trained"] >= 600 and result["resumes"] == 1
    records = run.read_metrics()
    iterations = [r["iteration"] for r in records]
    assert iterations == sorted(iterations)
    evals = _iterations(run, "eval")
    assert evals[0] == 0 and len(set(evals)) == len(evals) and evals[-1] >= 600
    assert checkpoint_at in evals and result["final"]["iteration"] == evals[-1]
    # batches completed before the checkpoint but after the last train record were kept in it,
    # and those logged after it were dropped with their records: each batch once, in order
    ids = [b["batch"] for r in records if r["kind"] == "train" for b in r.get("batches", [])]
    assert ids == list(range(len(ids))) and len(ids) > 2
    assert any(0.0 in b["weights"] for r in records for b in r.get("batches", []))  # DRM's mask


def test_batches_finished_before_a_checkpoint_but_not_yet_logged_survive_a_kill(
        tmp_path, monkeypatch):
    # train records every 250 steps, checkpoints every 150: the checkpoint at 150 holds every
    # batch finished so far, none of them logged; the kill comes before the next checkpoint
    extra = ["ood_eval=false", "eval_every_steps=150", "log_every_steps=250",
             "max_episode_steps=10", "batch_size=2"]
    _run_killed_at_third_eval(monkeypatch, cli_args("erm", tmp_path, extra))
    run = RunDir(tmp_path / "erm" / "seed0")
    assert run.load_checkpoint()["iteration"] < 250  # before the first train record
    assert cli_main(cli_args("erm", tmp_path, extra) + ["--resume"]) == 0
    ids = [b["batch"] for r in run.read_metrics() if r["kind"] == "train"
           for b in r.get("batches", [])]
    assert ids[0] == 0 and ids == list(range(len(ids))) and len(ids) > 3


def test_example_script_runs(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "sb3_td3_pdts.py"),
                           "--steps", "300"], capture_output=True, text=True, timeout=120,
                          env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "CVaR_0.9" in proc.stdout


def test_extended_run_equals_a_longer_run_resumed_where_the_short_one_ended(
        tmp_path, crash_after_first_checkpoint):
    # a fixed buffer: min(1e6, budget) would grow with the budget, and extending is refused then
    extra = ["ood_eval=false", "td3.buffer_size=1000", "eval_every_steps=300"]
    short, long_ = extra + ["total_steps=300"], extra + ["total_steps=600"]
    assert cli_main(cli_args("erm", tmp_path / "ext", short)) == 0
    run = RunDir(tmp_path / "ext" / "erm" / "seed0")
    short_result = run.read_result()
    assert cli_main(cli_args("erm", tmp_path / "ext", long_) + ["--extend"]) == 0
    result = run.read_result()
    assert result["budget"] == 600 and result["extensions"] == [{"from": 300, "to": 600}]
    assert result["extra"]["env_steps_trained"] == 600 and result["resumes"] == 1
    assert json.loads((run.path / "result.300.json").read_text()) == short_result
    assert run.read_config()["total_steps"] == 600

    # the reference: the 600-step run, cut right after its checkpoint at 300 and resumed
    calls, restore = crash_after_first_checkpoint()
    with pytest.raises(KeyboardInterrupt):
        cli_main(cli_args("erm", tmp_path / "ref", long_))
    restore()
    assert calls == [300]
    assert cli_main(cli_args("erm", tmp_path / "ref", long_) + ["--resume"]) == 0
    ref = RunDir(tmp_path / "ref" / "erm" / "seed0")
    assert run.read_metrics() == ref.read_metrics()
    assert result["final"] == ref.read_result()["final"]
    # nothing left to extend: the finished run is skipped
    assert cli_main(cli_args("erm", tmp_path / "ext", long_) + ["--extend"]) == 0
    assert run.read_result() == result


def test_extending_is_refused_where_the_budget_sets_more_than_the_end(tmp_path, capsys):
    extra = ["ood_eval=false", "eval_every_steps=300"]
    assert cli_main(cli_args("erm", tmp_path, extra + ["total_steps=300"])) == 0

    def refused(args: list[str]) -> str:
        capsys.readouterr()
        assert cli_main(args) == 2
        return capsys.readouterr().err

    longer = cli_args("erm", tmp_path, extra + ["total_steps=600"])
    assert "(or --extend, to lengthen it)" in refused(longer)
    assert "the replay buffer size would change from 300 to 600" in refused(longer + ["--extend"])
    other = cli_args("erm", tmp_path, extra + ["total_steps=600", "td3.gamma=0.9"])
    assert ("differ in td3.gamma; an extension may change only `total_steps`, `warmup_fraction`, "
            "`td3.buffer_size`") in refused(other + ["--extend"])
    assert "--extend" not in refused(other)
    shorter = cli_args("erm", tmp_path, extra + ["total_steps=150"])
    assert "`total_steps` must grow; got 300 -> 150" in refused(shorter + ["--extend"])
    run = RunDir(tmp_path / "erm" / "seed0")
    assert run.read_result()["budget"] == 300 and run.read_config()["total_steps"] == 300


def test_pdts_warmup_fraction_blocks_an_extension_unless_its_steps_stay(tmp_path, capsys):
    extra = ["ood_eval=false", "eval_every_steps=300", "td3.buffer_size=1000",
             "warmup_fraction=0.2"]
    assert cli_main(cli_args("pdts", tmp_path, extra + ["total_steps=300"])) == 0
    capsys.readouterr()
    assert cli_main(cli_args("pdts", tmp_path, extra + ["total_steps=600"]) + ["--extend"]) == 2
    assert "the uniform warm-up (env steps) would change from 60 to 120" in capsys.readouterr().err
    # the same warm-up steps, as a fraction of the longer budget
    longer = [e for e in extra if not e.startswith("warmup")] + ["warmup_fraction=0.1"]
    assert cli_main(cli_args("pdts", tmp_path, longer + ["total_steps=600"]) + ["--extend"]) == 0
    result = RunDir(tmp_path / "pdts" / "seed0").read_result()
    assert result["budget"] == 600 and result["extensions"] == [{"from": 300, "to": 600}]


def test_grid_extends_its_runs_in_worker_processes(tmp_path):
    def grid(steps: int, *flags: str) -> list[str]:
        args = ["grid", "lunarlander", "--methods", "erm", "--seeds", "0", "1", "--out",
                str(tmp_path), "--workers", "2", "--quiet", *flags]
        for item in TINY + ["ood_eval=false", "td3.buffer_size=1000", f"total_steps={steps}"]:
            args += ["--set", item]
        return args

    assert cli_main(grid(300)) == 0
    assert cli_main(grid(450, "--extend")) == 0
    for seed in (0, 1):
        run = RunDir(tmp_path / "erm" / f"seed{seed}")
        assert run.read_result()["extensions"] == [{"from": 300, "to": 450}]
        assert _iterations(run, "eval") == [0, 300, 450]


def test_load_policy_gives_the_checkpointed_td3_or_names_what_is_missing(tmp_path):
    from pdts.benchmarks.dr import load_policy

    assert cli_main(cli_args("erm", tmp_path, ["ood_eval=false"])) == 0
    run = tmp_path / "erm" / "seed0"
    model = load_policy(run)
    action, _ = model.predict(make_dr_env("pdts/LunarLanderDR-v0").reset(seed=0)[0],
                              deterministic=True)
    assert action.shape == (2,) and model.num_timesteps == 600
    with pytest.raises(InputDataError, match="must hold a run"):
        load_policy(tmp_path / "nothing")
    (run / "checkpoint.pt").unlink()
    with pytest.raises(InputDataError, match="must hold a checkpoint"):
        load_policy(run)


def test_the_landable_lunarlander_benchmark_trains_and_validates_on_powers_8_to_20():
    pytest.importorskip("Box2D")
    from pdts.benchmarks.registry import get_benchmark
    from pdts.envs import LANDABLE_LOW

    bench = get_benchmark("lunarlander-landable")
    for preset in ("default", "paper-methods", "paper"):
        config = bench.resolve("pdts", 0, preset=preset,
                               overrides={"n_envs": 1, "validation_tasks": 50,
                                          "td3.net_arch": [8, 8]})
        assert config["env_id"] == "pdts/LunarLanderDR-landable-v0"
    typed = bench.config_class.from_dict(config)
    space = bench.task_space(typed)
    assert space.low.tolist() == [LANDABLE_LOW] and space.high.tolist() == [20.0]
    from pdts.benchmarks.dr import DRExperiment

    exp = DRExperiment(typed)
    try:
        assert exp.space.low.tolist() == [LANDABLE_LOW]
        assert exp.val_tasks.min() >= LANDABLE_LOW and exp.val_tasks.max() <= 20.0
    finally:
        exp.close()
