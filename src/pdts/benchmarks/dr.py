"""Domain randomisation with TD3 (paper Sec. 4.2, App. C.4).

Three benchmarks, one per env of `pdts.envs`: `lunarlander-dr-v0` (main engine power in
[4, 20]; after training also the out-of-distribution sweep 1, 2, ..., 23 of Fig. 5b),
`pusher-dr-v0` (puck friction and damping) and `ergoreacher-dr-v0` (4 force limits, 4 max
velocities). Every episode's task comes from the method's sampler through
`pdts.integrations.sb3.TaskSamplingCallback`; the learner is SB3's TD3 with the authors' settings
on 10 sub-envs; risk = -return. The budget `total_steps` counts environment steps (`budget_counts`:
"trained" transitions, the authors' accounting, or "total"). The metric is the per-task mean
return over `eval_episodes` deterministic episodes on `validation_tasks` fixed held-out tasks
(same for every run), logged as the `test` split. Details: `docs/architecture.md`.

Presets (methods that train a risk model always get 100-task sampler batches and a uniform
warm-up over the first 10 % of the budget; the others 10-task batches):

- ``paper``: the authors' env (LunarLander side engine 6.0), one TD3 update per stored
  transition, their sampler and risk-learner settings (pools, gamma, UCB, GDRM eta = 0.01 on the
  risk, not their sign).
- ``paper-methods``: gymnasium's env and one TD3 update per 10 transitions, with the authors'
  sampler and risk-learner settings.
- ``default``: as ``paper-methods`` but every sampler at the library's defaults (DRM's
  alpha = 0.5: evaluate 20 episodes, train on the worst 10).
"""

from __future__ import annotations

import dataclasses
import functools
import io
import math
import random
import time
from collections import deque
from typing import Any

import numpy as np
import torch

from pdts.benchmarks.base import Benchmark
from pdts.errors import MissingDependencyError
from pdts.experiments import Evaluation, Metric, RunConfig, Schedule, Section, setting
from pdts.risk_models import RiskLearnerConfig
from pdts.samplers import make_sampler, method_info, sampler_settings
from pdts.seeding import numpy_rng, seed_sequence, spawn
from pdts.spaces import Box, TaskSpace

VALIDATION_SEED = 3_000_000
EVAL_EPISODE_SEED = 4_000_000
OOD_EPISODE_SEED = 5_000_000
MAX_BUFFER = 1_000_000
# what the protocol itself fixes (the `default` preset)
PROTOCOL_SAMPLERS: dict[str, dict[str, Any]] = {"drm": {"alpha": 0.5}}


@dataclasses.dataclass(frozen=True)
class TD3Config(Section):
    net_arch: list[int] = setting([256, 256], "hidden widths of actor and twin critics",
                                  minimum=1)
    learning_rate: float = setting(3e-4, "Adam step size", above=0)
    batch_size: int = setting(256, "minibatch size", minimum=1)
    gamma: float = setting(0.99, "discount factor", above=0, maximum=1)
    tau: float = setting(0.005, "target network update rate", above=0, maximum=1)
    policy_delay: int = setting(2, "critic updates per actor update", minimum=1)
    target_policy_noise: float = setting(0.2, "target policy smoothing noise", minimum=0)
    target_noise_clip: float = setting(0.5, "clip of the target smoothing noise", minimum=0)
    action_noise_sigma: float = setting(0.1, "Gaussian exploration noise", minimum=0)
    learning_starts: int = setting(1000, "transitions in the buffer before the first update",
                                   minimum=0)
    buffer_size: int | None = setting(None, "replay buffer size (None: min(1e6, budget))",
                                      minimum=1)
    train_freq: int = setting(1, "vector-env steps per update round", minimum=1)
    gradient_steps: int = setting(1, "gradient steps per round of `train_freq * n_envs` "
                                  "transitions entering training", minimum=1)
    buffer_rng: str = setting("own", "replay minibatches from the buffer's own seeded stream, "
                              "or from NumPy's global stream like SB3's buffers (the paper "
                              "presets: reproduces the published numbers)",
                              choices=("own", "sb3-global"))
    # 0 by default, so that every stored run reads as it ran (the authors explore with policy +
    # noise from the first step); rl-baselines3-zoo's TD3 takes its learning_starts as uniformly
    # random actions, docs/results/dr.md measures what that does
    random_warmup_steps: int = setting(0, "environment steps of uniformly random actions at the "
                                       "start (SB3's learning_starts exploration)", minimum=0,
                                       added="2026-12-18")
    # off by default, so that every stored run reads as it ran; docs/results/dr.md measures it
    fused_adam: bool = setting(False, "torch's fused Adam kernel for actor and critics (faster "
                               "updates at small widths; rounds differently from the loop)",
                               added="2026-12-17")


@dataclasses.dataclass(frozen=True)
class DRConfig(RunConfig):
    env_id: str = setting("pdts/LunarLanderDR-v0", "gymnasium id of the task-conditioned env")
    total_steps: int = setting(2_000_000, "environment-step budget", minimum=1)
    budget_counts: str = setting("trained", "which steps the budget counts",
                                 choices=("trained", "total"))
    eval_every_steps: int = setting(50_000, "budget steps between evaluations", minimum=1)
    eval_episodes: int = setting(5, "deterministic episodes per evaluation task", minimum=1)
    validation_tasks: int = setting(100, "fixed held-out evaluation tasks", minimum=1)
    validation_seed: int = setting(VALIDATION_SEED, "seed of the held-out tasks", minimum=0)
    eval_parallel: int = setting(50, "envs stepped together at evaluation", minimum=1)
    ood_eval: bool = setting(False, "run the out-of-distribution sweep after training")
    ood_tasks: list[float] = setting([], "task values of the out-of-distribution sweep")
    n_envs: int = setting(10, "training sub-envs", minimum=1)
    vec_env: str = setting("dummy", "vector env class", choices=("dummy", "subproc"))
    max_episode_steps: int | None = setting(None, "episode step limit (None: the env's)",
                                            minimum=1)
    batch_size: int = setting(10, "tasks per sampler call", minimum=1)
    warmup_fraction: float = setting(0.0, "fraction of the budget with uniform tasks",
                                     minimum=0, below=1)
    log_every_steps: int = setting(10_000, "budget steps between train records", minimum=1)
    td3: TD3Config = setting(TD3Config(), "TD3 settings")


class DRBenchmark(Benchmark):
    """A TD3 domain-randomisation benchmark; subclasses fix the env and its DR settings."""

    config_class = DRConfig
    env_class: str
    env_id: str
    paper_env_id: str
    eval_every_steps: int
    mpts_pool_ratio: float
    pdts_gamma: float
    ood_tasks: tuple[float, ...] = ()

    def paper_samplers(self) -> dict[str, dict[str, Any]]:
        """The authors' settings per method; a method missing here gets its defaults."""
        mpts = {"gamma0": 1.0, "gamma1": 5.0, "num_samples": 50}
        diverse = {"gamma": self.pdts_gamma, "objective": "min", "distance_coords": "unit",
                   "score_transform": "none"}
        return {
            "drm": {"alpha": 0.5},
            "gdrm": {"eta": 0.01},
            "mpts": {"pool_ratio": self.mpts_pool_ratio, "random_fraction": 0.5, **mpts},
            "pdts": {"pool_ratio": 64.0, **diverse},
            "mpts+p": {"pool_ratio": 64.0},
            "mpts+d": {"pool_ratio": 64.0, **mpts, **diverse},
        }

    def preset_values(self, method: str, preset: str) -> dict[str, Any]:
        risk_model = method_info(method).trains_risk_model
        if preset == "default":
            sampler = dict(PROTOCOL_SAMPLERS.get(method, {}))
        else:
            sampler = dict(self.paper_samplers().get(method, {}))
            if risk_model:
                accepted = sampler_settings(method)
                extra = {"model_inputs": "unit",
                         "risk_learner": dataclasses.asdict(RiskLearnerConfig.dr())}
                sampler = {**{k: v for k, v in extra.items() if k in accepted}, **sampler}
        td3 = TD3Config().to_dict()
        if preset != "default":
            td3["buffer_rng"] = "sb3-global"
        if preset == "paper":
            td3["gradient_steps"] = 10  # one update per stored transition with 10 envs
        return {
            "env_id": self.paper_env_id if preset == "paper" else self.env_id,
            "eval_every_steps": self.eval_every_steps,
            "ood_eval": bool(self.ood_tasks),
            "ood_tasks": list(self.ood_tasks),
            "batch_size": 100 if risk_model else 10,
            "warmup_fraction": 0.1 if risk_model else 0.0,
            "td3": td3,
            "sampler": sampler,
        }

    budget_field = "total_steps"
    extendable = True
    budget_relative = ("warmup_fraction", "td3.buffer_size")

    def budget_derived(self, config: RunConfig) -> dict[str, Any]:
        cfg: DRConfig = config  # type: ignore[assignment]
        return {"the uniform warm-up (env steps)": _warmup_steps(cfg),
                "the replay buffer size": _buffer_size(cfg)}

    def task_space(self, config: RunConfig) -> TaskSpace:
        try:
            import pdts.envs
            return getattr(pdts.envs, self.env_class).task_space
        except ImportError as exc:
            raise _missing() from exc

    def experiment(self, config: DRConfig) -> DRExperiment:  # type: ignore[override]
        return DRExperiment(config)


class LunarLanderDRBenchmark(DRBenchmark):
    name = "lunarlander-dr-v0"
    env_class = "LunarLanderDR"
    env_id = "pdts/LunarLanderDR-v0"
    paper_env_id = "pdts/LunarLanderDR-authors-v0"
    eval_every_steps = 50_000
    mpts_pool_ratio = 2.5
    pdts_gamma = 8.0
    ood_tasks = tuple(float(p) for p in range(1, 24))


class LunarLanderLandableBenchmark(LunarLanderDRBenchmark):
    """LunarLander DR on main engine powers [8, 20]: the part of the paper's [4, 20] that can be
    landed at all (below about 7.4 full throttle loses to gravity). Not a paper benchmark: the
    place to compare samplers at a budget where ERM lands (docs/results/dr.md). The same
    settings and presets as `lunarlander-dr-v0`, with this range's env in every preset (the
    authors' side engine is not used here)."""

    name = "lunarlander-landable-v0"
    env_id = paper_env_id = "pdts/LunarLanderDR-landable-v0"

    def task_space(self, config: RunConfig) -> TaskSpace:
        try:
            from pdts.envs import LANDABLE_LOW
            space = super().task_space(config)
        except ImportError as exc:
            raise _missing() from exc
        return Box([LANDABLE_LOW], space.high, names=space.names)


class PusherDRBenchmark(DRBenchmark):
    name = "pusher-dr-v0"
    env_class = "PusherDR"
    env_id = paper_env_id = "pdts/PusherDR-v0"
    eval_every_steps = 25_000
    mpts_pool_ratio = 5.0
    pdts_gamma = 0.05


class ErgoReacherDRBenchmark(DRBenchmark):
    name = "ergoreacher-dr-v0"
    env_class = "ErgoReacherDR"
    env_id = paper_env_id = "pdts/ErgoReacherDR-v0"
    eval_every_steps = 25_000
    mpts_pool_ratio = 25.0
    pdts_gamma = 1.0


def _missing() -> MissingDependencyError:
    return MissingDependencyError(
        "the DR benchmarks need gymnasium[box2d,mujoco] and stable-baselines3: "
        "pip install 'pdts[gym]'"
    )


def make_dr_env(env_id: str, max_episode_steps: int | None = None, **kwargs: Any) -> Any:
    """`gymnasium.make(env_id)` with the pdts envs registered (picklable for SubprocVecEnv)."""
    import gymnasium

    import pdts.envs  # noqa: F401  (importing registers the ids, also in SubprocVecEnv workers)

    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = int(max_episode_steps)
    return gymnasium.make(env_id, **kwargs)


def _warmup_steps(cfg: DRConfig) -> int:
    return round(cfg.warmup_fraction * cfg.total_steps)


def _buffer_size(cfg: DRConfig) -> int:
    return int(cfg.td3.buffer_size or min(MAX_BUFFER, max(cfg.total_steps, 1)))


def load_policy(run_dir: Any) -> Any:
    """The TD3 model (SB3 `TD3`, on CPU, without an env) of a DR run's last checkpoint.

    A checkpoint is written after every evaluation, so an unfinished run has one too; a
    finished run's is the one at its last evaluation. For looking at what a policy does
    (`benchmarks/pusher_probe.py`) or evaluating it elsewhere: `model.predict(obs,
    deterministic=True)`.

    Raises:
        InputDataError: `run_dir` holds no DR run or no checkpoint.
    """
    from pdts.errors import InputDataError
    from pdts.runs import RunDir

    run = RunDir(run_dir)
    if not run.started:
        raise InputDataError(f"`run_dir` must hold a run; {run.path} has no config.json")
    env_id = run.read_config().get("env_id")
    if not isinstance(env_id, str) or not env_id.startswith("pdts/"):
        raise InputDataError(f"`run_dir` must hold a DR run; {run.path} has env_id {env_id!r}")
    state = run.load_checkpoint()
    if state is None:
        raise InputDataError(f"`run_dir` must hold a checkpoint; {run.path} has none yet")
    try:
        from stable_baselines3 import TD3
    except ImportError as exc:  # pragma: no cover
        raise _missing() from exc
    return TD3.load(io.BytesIO(state["experiment"]["model"]), device="cpu")


def episode_returns(model: Any, env: Any, seeds: Any, options: dict[str, Any] | None = None
                    ) -> tuple[np.ndarray, np.ndarray | None]:
    """Deterministic episodes of `model` on `env`, one per seed in `seeds` (`reset(seed=...,
    options=options)`): their returns, and their success flags (`info["is_success"]` at the
    last step) or None for an env that does not report it. For single-env diagnostics; the
    benchmark's own evaluation batches many envs (`DRExperiment._rollouts`)."""
    returns, successes = [], []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed), options=options)
        total, done, info = 0.0, False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
        if "is_success" in info:
            successes.append(float(info["is_success"]))
    return np.asarray(returns), (np.asarray(successes) if successes else None)


def validation_tasks(cfg: DRConfig, space: TaskSpace) -> np.ndarray:
    """A run's fixed held-out tasks: `cfg.validation_tasks` draws from `space`, seeded by
    `cfg.validation_seed` alone (the same for every method and run)."""
    return space.sample(cfg.validation_tasks, numpy_rng(seed_sequence(cfg.validation_seed)))


def episode_seed(task: int, episode: int, episodes: int, seed0: int = EVAL_EPISODE_SEED) -> int:
    """The reset seed of evaluation episode `episode` (of `episodes`) on task number `task`."""
    return seed0 + task * episodes + episode


def _int_seed(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1)[0] % (2**31 - 1))


class DRExperiment:
    """One DR run as an `pdts.experiments.Experiment`; the budget unit is the environment step.

    SB3 draws from the global NumPy/torch/`random` streams (seeded by TD3's `seed`), so their
    states are part of the checkpoint.
    """

    metric = Metric("return", higher_is_better=True, split="test")
    selection = None

    def __init__(self, cfg: DRConfig) -> None:
        try:
            import gymnasium  # noqa: F401
            from stable_baselines3 import TD3
            from stable_baselines3.common.noise import NormalActionNoise
            from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

            import pdts.envs  # noqa: F401  (registers the ids)
            from pdts.integrations.sb3 import (
                FastModeTD3Policy,
                TaskReplayBuffer,
                TaskSamplingCallback,
                make_task_vec_env,
            )
        except ImportError as exc:  # pragma: no cover
            raise _missing() from exc
        torch.set_num_threads(1)
        self._TD3 = TD3
        self.cfg = cfg
        self.schedule = Schedule(cfg.total_steps, cfg.eval_every_steps, cfg.log_every_steps)
        td3 = cfg.td3
        s_sampler, s_feeder, s_model, s_env = spawn(cfg.seed, 4)
        probe = self._make_env()
        self.space = probe.unwrapped.task_space
        probe.close()
        sampler = make_sampler(cfg.method, self.space, batch_size=cfg.batch_size,
                               seed=s_sampler, **cfg.sampler)
        self.env_seed = _int_seed(s_env)
        self.callback = TaskSamplingCallback(
            sampler, learning_starts=td3.learning_starts,
            updates_per_transition=td3.gradient_steps / (td3.train_freq * cfg.n_envs),
            warmup_steps=_warmup_steps(cfg), seed=s_feeder,
            env_seed=self.env_seed,
        )
        self.callback.feeder.add_listener(self._on_batch)
        vec_cls = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}[cfg.vec_env]
        self.venv = make_task_vec_env(
            functools.partial(make_dr_env, cfg.env_id, cfg.max_episode_steps), cfg.n_envs,
            vec_cls)
        act_dim = self.venv.action_space.shape[0]
        self.model = TD3(
            # SB3's "MlpPolicy" for TD3 with the mode flags written directly (bitwise the same
            # training, tests/benchmarks/test_dr.py; SB3's switch was 7.7 % of a
            # one-update-per-transition run at 64-64)
            FastModeTD3Policy, self.venv, learning_rate=td3.learning_rate,
            buffer_size=_buffer_size(cfg), learning_starts=td3.random_warmup_steps,
            batch_size=td3.batch_size,
            tau=td3.tau, gamma=td3.gamma, train_freq=(td3.train_freq, "step"),
            gradient_steps=td3.gradient_steps,
            action_noise=NormalActionNoise(np.zeros(act_dim),
                                           td3.action_noise_sigma * np.ones(act_dim)),
            replay_buffer_class=TaskReplayBuffer,
            replay_buffer_kwargs={"sb3_global_rng": td3.buffer_rng == "sb3-global"},
            # torch's CPU Adam defaults to a Python loop over the parameters; `foreach` does the
            # same per-element arithmetic in one call (bitwise the same parameters, checked in
            # tests/benchmarks/test_dr.py) and is a few % faster at one update per transition
            # (benchmarks/td3_speed.py). Not a setting, because it cannot change a result.
            policy_kwargs={"net_arch": list(td3.net_arch), "optimizer_kwargs": (
                {"fused": True} if td3.fused_adam else {"foreach": True})},
            policy_delay=td3.policy_delay,
            target_policy_noise=td3.target_policy_noise,
            target_noise_clip=td3.target_noise_clip, seed=_int_seed(s_model), device="cpu",
            verbose=0,
        )
        self.val_tasks = validation_tasks(cfg, self.space)
        self._eval_pools: dict[str, list[Any]] = {}
        self.recent_returns: deque[float] = deque(maxlen=100)
        self.window_pearson: list[float] = []
        self.window_batches: list[dict[str, Any]] = []
        self.resumes = 0
        self.ood: dict[str, Any] | None = None
        self.ood_s = 0.0
        self.callback.init_callback(self.model)  # so the step counters read this model's buffer

    def _make_env(self, **kwargs: Any) -> Any:
        return make_dr_env(self.cfg.env_id, self.cfg.max_episode_steps, **kwargs)

    def counter(self) -> int:
        cb = self.callback
        return cb.env_steps_trained if self.cfg.budget_counts == "trained" \
            else cb.env_steps_total

    # ---------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        model_bytes, buffer_bytes = io.BytesIO(), io.BytesIO()
        self.model.save(model_bytes)
        self.model.save_replay_buffer(buffer_bytes)
        return {
            "model": model_bytes.getvalue(), "replay_buffer": buffer_bytes.getvalue(),
            "callback": self.callback.state_dict(),
            "rng": {"numpy": np.random.get_state(), "torch": torch.get_rng_state(),
                    "random": random.getstate()},
            "recent_returns": list(self.recent_returns),
            "window_pearson": list(self.window_pearson), "resumes": self.resumes,
            "window_batches": list(self.window_batches),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Episodes running at the checkpoint restart with the same tasks on fresh envs, with
        fresh episode seeds: a resumed run reaches the same budget with a complete metrics
        stream, but is not bitwise identical to an uninterrupted one."""
        self.model = self._TD3.load(io.BytesIO(state["model"]), env=self.venv, device="cpu")
        self.model.load_replay_buffer(io.BytesIO(state["replay_buffer"]))
        self.callback.load_state_dict(state["callback"])
        self.resumes = int(state["resumes"]) + 1
        self.callback.env_seed = self.env_seed + 7919 * self.resumes
        np.random.set_state(state["rng"]["numpy"])
        torch.set_rng_state(state["rng"]["torch"])
        random.setstate(state["rng"]["random"])
        self.recent_returns.extend(state["recent_returns"])
        self.window_pearson = list(state["window_pearson"])
        self.window_batches = list(state.get("window_batches", []))  # older checkpoints: none
        self.callback.init_callback(self.model)

    # ---------------------------------------------------------------- training
    def train(self, until: int) -> None:
        n_envs = self.cfg.n_envs
        first = True
        while self.counter() < until:
            need = until - self.counter()
            if not first:  # the trained counter lags (DRM: kept episodes arrive in bursts)
                need = max(need, 20 * n_envs)
            first = False
            need = math.ceil(need / n_envs) * n_envs
            self.model.learn(total_timesteps=need, callback=self.callback,
                             reset_num_timesteps=False, log_interval=None)

    def _on_batch(self, batch: Any) -> None:
        # every completed sampler batch goes into the next train record, so a run's metrics
        # hold the whole (task, return) sequence its sampler saw: risk models can be compared on
        # it offline (benchmarks/risk_replay.py) without re-running TD3
        self.window_batches.append({
            "batch": int(batch.batch), "tasks": batch.tasks.tolist(),
            "returns": batch.returns.tolist(), "lengths": batch.lengths.tolist(),
            "weights": batch.weights.tolist()})
        value = self.callback.sampler.stats.get("pearson")
        if value is not None and math.isfinite(value):
            self.window_pearson.append(float(value))

    def train_record(self) -> dict[str, Any]:
        cb = self.callback
        self.recent_returns.extend(cb.episode_returns)
        cb.episode_returns.clear()
        record: dict[str, Any] = {
            "episode_return": (float(np.mean(self.recent_returns)) if self.recent_returns
                               else None),
            "evaluations": cb.sampler.num_evaluations, "tasks_issued": cb.feeder.tasks_issued,
            "episodes": cb.feeder.episodes_finished, **self._counters(),
        }
        if self.window_pearson:
            record["pearson"] = float(np.mean(self.window_pearson))
        self.window_pearson = []
        if self.window_batches:
            record["batches"] = self.window_batches
        self.window_batches = []
        return record

    def _counters(self) -> dict[str, int]:
        cb = self.callback
        return {"env_steps_total": cb.env_steps_total, "env_steps_trained": cb.env_steps_trained,
                "gradient_updates": self.callback.gradient_updates}

    # ---------------------------------------------------------------- evaluation
    def _rollouts(self, tasks: np.ndarray, episodes: int, seed0: int, pool: str,
                  **env_kwargs: Any) -> tuple[np.ndarray, np.ndarray | None]:
        """Mean return per task over `episodes` deterministic episodes (batched over envs), and
        the fraction of them that ended in success (`info["is_success"]` at the last step; None
        for envs that do not report it, like LunarLander)."""
        size = self.cfg.eval_parallel
        envs = self._eval_pools.setdefault(pool, [])
        jobs = [(j, e) for j in range(tasks.shape[0]) for e in range(episodes)]
        while len(envs) < min(size, len(jobs)):
            envs.append(self._make_env(**env_kwargs))
        returns = np.zeros((tasks.shape[0], episodes))
        success = np.zeros((tasks.shape[0], episodes))
        reports_success = False
        for start in range(0, len(jobs), size):
            group = jobs[start:start + size]
            obs = np.stack([
                np.asarray(envs[k].reset(seed=episode_seed(j, e, episodes, seed0),
                                         options={"task": tasks[j]})[0])
                for k, (j, e) in enumerate(group)
            ])
            active = np.ones(len(group), dtype=bool)
            acc = np.zeros(len(group))
            while active.any():
                idx = np.flatnonzero(active)
                actions, _ = self.model.predict(obs[idx], deterministic=True)
                for a, k in zip(actions, idx):
                    o, r, terminated, truncated, info = envs[k].step(a)
                    obs[k] = o
                    acc[k] += float(r)
                    if terminated or truncated:
                        active[k] = False
                        if "is_success" in info:
                            reports_success = True
                            j, e = group[k]
                            success[j, e] = float(info["is_success"])
            for k, (j, e) in enumerate(group):
                returns[j, e] = acc[k]
        return returns.mean(axis=1), (success.mean(axis=1) if reports_success else None)

    def evaluate(self) -> Evaluation:
        per_task, success = self._rollouts(self.val_tasks, self.cfg.eval_episodes,
                                           EVAL_EPISODE_SEED, "val")
        cb = self.callback
        extra = {"env_steps_total": cb.env_steps_total, "env_steps_trained": cb.env_steps_trained,
                 "test_min": float(per_task.min()), "test_std": float(per_task.std())}
        if success is not None:  # Pusher, ErgoReacher: the fraction of successful episodes
            extra["test_success"] = float(success.mean())
        return Evaluation({"test": per_task}, extra=extra)

    def finish(self) -> dict[str, Any]:
        cfg, cb = self.cfg, self.callback
        if cfg.ood_eval and cfg.ood_tasks:
            t0 = time.perf_counter()
            values = np.asarray(cfg.ood_tasks, dtype=np.float64)
            per, _ = self._rollouts(values[:, None], cfg.eval_episodes, OOD_EPISODE_SEED, "ood",
                                    task_low=float(values.min()), task_high=float(values.max()))
            self.ood_s += time.perf_counter() - t0
            self.ood = {"name": self.space.names[0].replace("_", " "), "values": values.tolist(),
                        "training_range": [float(self.space.low[0]), float(self.space.high[0])],
                        "per_value": per.tolist()}
        return {"evaluations": cb.sampler.num_evaluations, "extra": {
            **self._counters(), "budget_counts": cfg.budget_counts,
            "tasks_issued": cb.feeder.tasks_issued, "episodes": cb.feeder.episodes_finished}}

    def metadata(self) -> dict[str, Any]:
        return {"metric": dataclasses.asdict(self.metric), "budget_unit": "env steps",
                "task_space": self.space.to_config(), "axis_names": list(self.space.names),
                "ood": self.ood, "histogram": None}

    def timers(self) -> dict[str, float]:
        return {"ood": self.ood_s}

    def close(self) -> None:
        for pool in self._eval_pools.values():
            for env in pool:
                env.close()
        self._eval_pools.clear()
        self.venv.close()
