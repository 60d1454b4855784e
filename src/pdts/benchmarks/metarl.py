"""Meta-RL with MAML-TRPO on MuJoCo task families (paper Sec. 5.1, App. C.3).

Benchmarks `reacherpos-v0`, `walker2dvel-v0`, `walker2dmassvel-v0`, `halfcheetahvel-v0` and
`halfcheetahmassvel-v0`, one per env of `pdts.envs.metarl`. Per iteration the sampler proposes
tasks (20; DRM 40), each gets 20 support trajectories, one second-order inner step and 20 query
trajectories, the risk label (`pdts.benchmarks.metarl_tasks.risk_label`) goes to the sampler,
and TRPO takes the weighted outer step (`pdts.metarl.maml_trpo`). The budget is the iteration.

Evaluation every `eval_every` iterations, after each of the last `final_evals` (and at 0 and
the end):

- ``test`` (the reported split; the authors' meta-test): `test_tasks` (100) fixed uniform tasks,
  20 support trajectories, one adaptation step, 20 query trajectories; the per-task mean query
  return. CVaR_0.95 is logged too (`test_cvar0.95`).
- ``val`` (the authors' validation during training): `validation_tasks` tasks (40 uniform, or
  the authors' grid: 40 values in 1-d, 7 x 7 in 2-d), `validation_trajectories` each, per-task
  means, or every trajectory's return (`validation_cvar="trajectory"`, the authors').

Presets:

- ``paper``: the authors' protocol (validation grid, 100 trajectories, CVaR over trajectories),
  their sampler settings (MPTS pool 1.5 B with the random half, duplicate-free; uniform warm-up
  for 50 iterations) and GDRM as theirs: `softmax(0.001 x (-mean query return))`. PDTS's
  Meta-RL code was never released: pool 64 B, the DR selection (min distance, unit coords,
  gamma 1) and MPTS's warm-up are our reconstruction.
- ``paper-methods``: our protocol (40 uniform validation tasks, 20 trajectories, per-task CVaR)
  with the authors' sampler settings; GDRM gets `eta = 1` on the standardised label.
- ``default``: our protocol, every sampler at the library's defaults, plus what the protocol
  fixes (DRM alpha 0.5; a uniform warm-up over the first 10 % for risk-model methods).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
import torch

from pdts.benchmarks.base import Benchmark
from pdts.benchmarks.metarl_tasks import (
    LABELS, adapted_returns, grid_tasks, risk_label, uniform_tasks,
)
from pdts.errors import InputDataError, MissingDependencyError
from pdts.experiments import Evaluation, Metric, RunConfig, Schedule, setting
from pdts.experiments.runner import IterationCounted
from pdts.metrics import cvar
from pdts.samplers import make_sampler, method_info, sampler_settings
from pdts.seeding import numpy_rng, spawn, torch_generator
from pdts.spaces import TaskSpace

VALIDATION_SEED = 6_000_000
TEST_SEED = 7_000_000
EVAL_NOISE_SEED = 8_000_000
# the authors' Meta-RL risk learner (MPTS `MetaRL/arguments.py`); labels are already z-scored
META_RL_RISK_LEARNER = dict(lr=5e-3, beta=1e-4, z_samples=1, reconstruction="mean",
                            steps_per_update=10, label_norm="none")
PROTOCOL_SAMPLERS: dict[str, dict[str, Any]] = {"drm": {"alpha": 0.5}}
PAPER_SAMPLERS: dict[str, dict[str, Any]] = {
    "drm": {"alpha": 0.5},
    "gdrm": {"eta": 1.0},
    "mpts": {"pool_size": 30, "gamma0": 1.0, "gamma1": 5.0, "num_samples": 50,
             "random_fraction": 0.5},
    "pdts": {"pool_size": 1280, "gamma": 1.0, "objective": "min", "distance_coords": "unit",
             "score_transform": "none"},
}
PAPER_ONLY: dict[str, dict[str, Any]] = {"gdrm": {"eta": 0.001}}


@dataclasses.dataclass(frozen=True)
class MetaRLConfig(RunConfig):
    env_id: str = setting("pdts/ReacherPos-v0", "gymnasium id of the task-conditioned env")
    iterations: int = setting(250, "meta-iterations (the budget)", minimum=1)
    batch_size: int = setting(20, "tasks per meta-iteration B (meta-batch)", minimum=1)
    trajectories: int = setting(20, "support and query trajectories per task", minimum=1)
    horizon: int | None = setting(None, "steps per trajectory (None: the env's)", minimum=1)
    hidden: list[int] = setting([64, 64], "hidden widths of the Gaussian MLP policy", minimum=1)
    fast_lr: float = setting(0.1, "inner-step size", above=0)
    discount: float = setting(0.99, "discount factor (named apart from PDTS's diversity "
                              "`gamma`)", above=0, maximum=1)
    gae_lambda: float = setting(1.0, "GAE lambda", minimum=0, maximum=1)
    max_kl: float = setting(0.01, "TRPO trust-region radius", above=0)
    cg_iters: int = setting(10, "conjugate-gradient iterations", minimum=1)
    cg_damping: float = setting(1e-5, "conjugate-gradient damping", minimum=0)
    ls_steps: int = setting(15, "line-search steps", minimum=1)
    ls_ratio: float = setting(0.8, "line-search backtracking ratio", above=0, below=1)
    risk_label: str = setting("last_step", "risk label of a task", choices=LABELS)
    warmup_fraction: float = setting(0.0, "fraction of the iterations with uniform tasks (the "
                                     "risk model still trains)", minimum=0, below=1)
    warmup_iterations: int | None = setting(None, "uniform iterations (None: warmup_fraction x "
                                            "iterations)", minimum=0)
    eval_every: int = setting(10, "iterations between evaluations", minimum=1)
    final_evals: int = setting(0, "also evaluate after each of the last K iterations (the "
                               "paper's final numbers average its last 10 meta-tests)",
                               minimum=0, added="2026-12-18")
    test_tasks: int = setting(100, "fixed meta-test tasks", minimum=1)
    test_trajectories: int = setting(20, "support and query trajectories per meta-test task",
                                     minimum=1)
    validation_tasks: int = setting(40, "validation tasks (0: none)", minimum=0)
    validation_grid: bool = setting(False, "validation tasks on the authors' grid")
    validation_trajectories: int = setting(20, "support and query trajectories per validation "
                                           "task", minimum=1)
    validation_cvar: str = setting("task", "validation values: per-task means or every "
                                   "trajectory (the authors')", choices=("task", "trajectory"))
    log_every: int = setting(1, "iterations between train records", minimum=1)
    histogram_bins: int = setting(20, "bins per axis of the trained-task histogram (2-d)",
                                  minimum=1)

    def check(self) -> None:
        if self.final_evals > self.iterations:
            raise InputDataError(f"`final_evals` must be <= iterations; got {self.final_evals} "
                                 f"> {self.iterations}")


class MetaRLBenchmark(Benchmark):
    """A MAML-TRPO benchmark; subclasses fix the env."""

    config_class = MetaRLConfig
    env_id: str

    def preset_values(self, method: str, preset: str) -> dict[str, Any]:
        risk_model = method_info(method).trains_risk_model
        values: dict[str, Any] = {"env_id": self.env_id}
        if preset == "default":
            sampler = dict(PROTOCOL_SAMPLERS.get(method, {}))
            values["warmup_fraction"] = 0.1 if risk_model else 0.0
        else:
            sampler = dict(PAPER_SAMPLERS.get(method, {}))
            if preset == "paper":
                sampler.update(PAPER_ONLY.get(method, {}))
            if risk_model:
                accepted = sampler_settings(method)
                extra = {"model_inputs": "raw", "risk_learner": dict(META_RL_RISK_LEARNER)}
                sampler = {**{k: v for k, v in extra.items() if k in accepted}, **sampler}
                values["warmup_iterations"] = 50
        if preset == "paper":
            values.update(validation_grid=True, validation_trajectories=100,
                          validation_cvar="trajectory")
            if method == "gdrm":
                values["risk_label"] = "return"
        values["sampler"] = sampler
        return values

    def task_space(self, config: RunConfig) -> TaskSpace:
        return _family(config.env_id).task_space  # type: ignore[attr-defined]

    def experiment(self, config: MetaRLConfig) -> MetaRLExperiment:  # type: ignore[override]
        return MetaRLExperiment(config)


def _family(env_id: str) -> Any:
    try:
        from pdts.envs.metarl import FAMILIES
    except ImportError as exc:  # pragma: no cover
        raise MissingDependencyError("the Meta-RL benchmarks need gymnasium[mujoco]: "
                                     "pip install 'pdts[gym]'") from exc
    if env_id not in FAMILIES:
        from pdts.errors import UnknownNameError
        raise UnknownNameError(f"`env_id` must be one of {sorted(FAMILIES)}; got {env_id!r}")
    return FAMILIES[env_id]


def _bench(name: str, env: str) -> type[MetaRLBenchmark]:
    return type(f"{env}Benchmark", (MetaRLBenchmark,),
                {"name": name, "env_id": f"pdts/{env}-v0", "__module__": __name__})


ReacherPosBenchmark = _bench("reacherpos-v0", "ReacherPos")
Walker2dVelBenchmark = _bench("walker2dvel-v0", "Walker2dVel")
Walker2dMassVelBenchmark = _bench("walker2dmassvel-v0", "Walker2dMassVel")
HalfCheetahVelBenchmark = _bench("halfcheetahvel-v0", "HalfCheetahVel")
HalfCheetahMassVelBenchmark = _bench("halfcheetahmassvel-v0", "HalfCheetahMassVel")


class MetaRLExperiment(IterationCounted):
    """One MAML-TRPO run as a `pdts.experiments.Experiment`; the budget unit is the iteration.

    Every stream (sampler, reset noise, action noise, policy init, warm-up tasks) derives from
    the run seed and is checkpointed, so a resumed run is identical to an uninterrupted one.
    """

    metric = Metric("return", higher_is_better=True, split="test")
    selection = None

    def __init__(self, cfg: MetaRLConfig) -> None:
        from pdts.metarl.maml_trpo import MAMLTRPO, MAMLSettings
        from pdts.metarl.memory import keep_freed_memory
        from pdts.metarl.policy import init_policy
        from pdts.metarl.rollout import BatchedSampler
        from pdts.metarl.trpo import TRPOSettings

        torch.set_num_threads(1)
        keep_freed_memory()  # the outer step page-faults its memory in again otherwise
        self.cfg = cfg
        self.schedule = Schedule(cfg.iterations, cfg.eval_every, cfg.log_every,
                                 dense_tail=cfg.final_evals)
        self.family = _family(cfg.env_id)()
        self.space = self.family.task_space
        s_sampler, s_reset, s_action, s_model, s_warm = spawn(cfg.seed, 5)
        self.sampler = make_sampler(cfg.method, self.space, batch_size=cfg.batch_size,
                                    seed=s_sampler, **cfg.sampler)
        self.rng, self.gen = numpy_rng(s_reset), torch_generator(s_action)
        self.warm_rng = numpy_rng(s_warm)
        params = init_policy(self.family.OBS_DIM, self.family.act_dim, tuple(cfg.hidden),
                             generator=torch_generator(s_model))
        self.learner = MAMLTRPO(
            params, MAMLSettings(cfg.fast_lr, cfg.discount, cfg.gae_lambda),
            TRPOSettings(cfg.max_kl, cfg.cg_iters, cfg.cg_damping, cfg.ls_steps, cfg.ls_ratio))
        self.rollouts = BatchedSampler(self.family, cfg.horizon)
        self.eval_rollouts = BatchedSampler(self.family, cfg.horizon)
        self.warmup = (cfg.warmup_iterations if cfg.warmup_iterations is not None
                       else int(round(cfg.warmup_fraction * cfg.iterations)))
        self.test_set = uniform_tasks(self.space, cfg.test_tasks, TEST_SEED)
        self.val_set = None
        if cfg.validation_tasks:
            self.val_set = (grid_tasks(self.space, cfg.validation_tasks) if cfg.validation_grid
                            else uniform_tasks(self.space, cfg.validation_tasks, VALIDATION_SEED))
        self.iteration = 0
        self.env_steps = 0
        bins = cfg.histogram_bins
        self.hist = np.zeros((2, bins, bins)) if self.space.dim == 2 else None
        self.parts = {"rollout": 0.0, "learner": 0.0, "sampler": 0.0}
        self.window: list[dict[str, float]] = []

    def _step(self) -> None:
        cfg = self.cfg
        t0 = time.perf_counter()
        if self.iteration < self.warmup:
            tasks = self.space.sample(cfg.batch_size, self.warm_rng)
            self.sampler.num_evaluations += tasks.shape[0]  # evaluated like any other task
        else:
            tasks = self.sampler.sample()
        t1 = time.perf_counter()
        n = cfg.trajectories
        support = self.rollouts.sample(tasks, self.learner.params, n, rng=self.rng,
                                       generator=self.gen, batched_params=False)
        adapted = self.learner.adapt(support)
        query = self.rollouts.sample(tasks, adapted, n, rng=self.rng, generator=self.gen,
                                     batched_params=True)
        t2 = time.perf_counter()
        risks = risk_label(query, cfg.risk_label)
        # ones (ERM, MPTS, PDTS), DRM's worst-half mask, or GDRM's softmax weights
        weights = np.asarray(self.sampler.update(tasks, risks), dtype=np.float64)
        t3 = time.perf_counter()
        result = self.learner.step(support, query, weights)
        t4 = time.perf_counter()
        self.parts["sampler"] += (t1 - t0) + (t3 - t2)
        self.parts["rollout"] += t2 - t1
        self.parts["learner"] += t4 - t3
        self.env_steps += int(support.mask.sum() + query.mask.sum())
        if self.hist is not None:
            trained = tasks[weights > 0]
            bins = cfg.histogram_bins
            idx = np.minimum((self.space.to_unit(trained) * bins).astype(int), bins - 1)
            np.add.at(self.hist[int(self.iteration >= cfg.iterations // 2)],
                      (idx[:, 0], idx[:, 1]), 1)
        record = {"support_return": float(support.returns().mean()),
                  "query_return": float(query.returns().mean()),
                  "trpo_accepted": float(result.accepted), "trpo_kl": result.kl,
                  "trpo_step_size": result.step_size,
                  "surrogate_change": result.loss_after - result.loss_before,
                  "iteration_s": t4 - t0}
        pearson = self.sampler.stats.get("pearson")
        if pearson is not None and np.isfinite(pearson) and self.iteration >= self.warmup:
            record["pearson"] = float(pearson)
        self.window.append(record)

    def train_record(self) -> dict[str, Any]:
        keys = sorted({k for r in self.window for k in r})
        record: dict[str, Any] = {k: float(np.mean([r[k] for r in self.window if k in r]))
                                  for k in keys}
        record.update(evaluations=self.sampler.num_evaluations, env_steps=self.env_steps)
        self.window = []
        return record

    def evaluate(self) -> Evaluation:
        cfg = self.cfg
        test = adapted_returns(self.learner, self.eval_rollouts, self.test_set,
                               cfg.test_trajectories, TEST_SEED + EVAL_NOISE_SEED)
        per_task = {"test": test.mean(1)}
        if self.val_set is not None:
            val = adapted_returns(self.learner, self.eval_rollouts, self.val_set,
                                  cfg.validation_trajectories, VALIDATION_SEED + EVAL_NOISE_SEED)
            per_task["val"] = val.reshape(-1) if cfg.validation_cvar == "trajectory" \
                else val.mean(1)
        return Evaluation(per_task, extra={
            "test_cvar0.95": cvar(per_task["test"], 0.95, returns=True),
            "env_steps": self.env_steps})

    def finish(self) -> dict[str, Any]:
        return {"evaluations": self.sampler.num_evaluations,
                "extra": {"env_steps": self.env_steps, "warmup_iterations": self.warmup}}

    def metadata(self) -> dict[str, Any]:
        space = self.space
        histogram = None
        if self.hist is not None:
            histogram = {"axes": [0, 1], "bins": self.cfg.histogram_bins,
                         "extent": [[float(lo), float(hi)]
                                    for lo, hi in zip(space.low, space.high)],
                         "counts": self.hist.tolist()}
        return {"metric": dataclasses.asdict(self.metric), "budget_unit": "iteration",
                "task_space": space.to_config(), "axis_names": list(space.names), "ood": None,
                "histogram": histogram}

    def timers(self) -> dict[str, float]:
        return dict(self.parts)

    def state_dict(self) -> dict[str, Any]:
        return {"iteration": self.iteration, "env_steps": self.env_steps,
                "params": {k: v.clone() for k, v in self.learner.params.items()},
                "sampler": self.sampler.state_dict(),
                "rng": self.rng.bit_generator.state, "warm_rng": self.warm_rng.bit_generator.state,
                "gen": self.gen.get_state(),
                "hist": None if self.hist is None else self.hist.copy(),
                "parts": dict(self.parts), "window": [dict(r) for r in self.window]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.iteration, self.env_steps = int(state["iteration"]), int(state["env_steps"])
        self.learner.params = {k: v.clone() for k, v in state["params"].items()}
        self.sampler.load_state_dict(state["sampler"])
        self.rng.bit_generator.state = state["rng"]
        self.warm_rng.bit_generator.state = state["warm_rng"]
        self.gen.set_state(state["gen"])
        self.hist = None if state["hist"] is None else np.asarray(state["hist"])
        self.parts = dict(state["parts"])
        self.window = [dict(r) for r in state["window"]]

    def close(self) -> None:
        """Nothing to release (MuJoCo data is freed with the object)."""
