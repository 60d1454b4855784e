"""Domain randomisation with TD3 (paper Sec. 4.2; official-code-notes.md Sec. 6.2).

Three benchmarks, one per env of `pdts.envs`: `lunarlander-dr-v0` (main engine power in [4, 20]),
`pusher-dr-v0` (puck friction and damping) and `ergoreacher-dr-v0` (4 force limits and 4 max
velocities). Every episode's task is drawn by the method's sampler through
`pdts.integrations.sb3.TaskSamplingCallback`; the learner is Stable-Baselines3's TD3 with the
authors' settings (actor and twin critics 256-256, Adam 3e-4, minibatch 256, gamma 0.99, tau
0.005, policy delay 2, target noise 0.2 clipped at 0.5, Gaussian exploration sigma 0.1 with no
random warm-start, updates once the buffer holds 1000 transitions, buffer 1e6 or the budget if
smaller) on `n_envs = 10` sub-envs.

Methods (risk = -return; weights act on TD3 as described in `pdts.integrations.sb3`):

- erm: 10 uniform tasks per sampler call. drm: evaluates 20, trains on the worst 10 episodes
  only (the others never enter the replay buffer). gdrm: 10 uniform tasks, transitions weighted by
  `10 * softmax(eta * risk)` with eta = 0.01 (sampled in proportion to the weight). The authors'
  DR code used softmax(+eta * return), which up-weights *easy* tasks (notes Sec. 8 #2); we use
  the risk in BOTH presets, i.e. the authors' sign is not reproduced.
- mpts / pdts: 100 tasks per sampler call (the authors' acquisition batch nagents 10 x rollout
  10; here consumed by the 10 sub-envs as their episodes end), risk learner
  `RiskLearnerConfig.dr()` on unit-cube inputs, uniform warm-up for the first 10 % of the budget
  (`warmup_fraction`, counted in environment steps by the task feeder; the risk learner trains
  on the warm-up batches). MPTS: pool 2.5 x / 5 x / 25 x (Lunar / Pusher / Ergo), UCB with M =
  50, gamma0 = 1, gamma1 = 5, half the batch random. PDTS: pool 64 x, one posterior draw,
  min-distance diversity greedy on the unit cube, gamma 8 / 0.05 / 1.

One TD3 update schedule for every method: `td3.gradient_steps` gradient steps per
`td3.train_freq * n_envs` transitions that *enter training* (default 1 per 10, i.e. SB3's
train_freq=1, gradient_steps=1 for 10 envs; "paper" preset: 10 per 10, the authors' one update per
stored transition). DRM's kept episodes enter in bursts when their batch is judged and get their
updates then. The budget `total_steps` (default 2e6, the paper's) counts `budget_counts`:
"trained" (the authors' accounting: transitions that entered training, so DRM interacts about
twice as much) or "total" (all interaction). Both counters are logged: `env_steps_total` and
`env_steps_trained`. `iteration` in metrics.jsonl is the budget counter.

Evaluation (fixes notes Sec. 8 #8): a fixed held-out set of `validation_tasks` (100) tasks drawn
from the task space with their own seed (`validation_seed`, independent of the run seed, so the
same for every method and run), every `eval_every_steps` of the budget (50000 Lunar, 25000
Pusher/Ergo) and at the end; each task runs `eval_episodes` (5) deterministic episodes with fixed
episode seeds; metrics per-task mean return, its mean and CVaR_0.5/0.7/0.9 (lower tail). After
training LunarLander also runs the out-of-distribution sweep of main engine power 1, 2, ..., 23
(the paper's Fig. 5b).

Presets: "default" (ours) uses gymnasium's LunarLander side engine 0.6 and 1 TD3 update per 10
transitions; "paper" uses the authors' side engine 6.0 (`pdts/LunarLanderDR-authors-v0`) and 1
update per transition. Everything else is the same.

Resume: a checkpoint (TD3 weights and optimisers, the replay buffer, the sampler and task
feeder, RNG states, counters) is written at every evaluation; an interrupted run continues from
the last one. Episodes that were running at the checkpoint are restarted with the same tasks on
fresh envs, so a resumed run is not bitwise identical to an uninterrupted one, but it reaches the
same step budget with a complete metrics stream.
"""

from __future__ import annotations

import functools
import io
import math
import random
import time
from collections import deque
from dataclasses import asdict
from typing import Any

import numpy as np
import torch

from pdts.benchmarks.base import Benchmark, Progress
from pdts.errors import InputDataError, MissingDependencyError
from pdts.metrics import cvar
from pdts.risk_learner import RiskLearnerConfig
from pdts.runs import RunDir
from pdts.samplers import make_sampler
from pdts.seeding import numpy_rng, seed_sequence, spawn

VALIDATION_SEED = 3_000_000
EVAL_EPISODE_SEED = 4_000_000
OOD_EPISODE_SEED = 5_000_000
ALPHAS = (0.5, 0.7, 0.9)
MAX_BUFFER = 1_000_000

_TD3 = {
    "net_arch": [256, 256], "learning_rate": 3e-4, "batch_size": 256, "gamma": 0.99,
    "tau": 0.005, "policy_delay": 2, "target_policy_noise": 0.2, "target_noise_clip": 0.5,
    "action_noise_sigma": 0.1, "learning_starts": 1000, "buffer_size": None,
    "train_freq": 1, "gradient_steps": 1,
}


def _model_based(extra: dict[str, Any]) -> dict[str, Any]:
    return {"model_inputs": "unit", "risk_learner": asdict(RiskLearnerConfig.dr()), **extra}


def summarise(per_task: np.ndarray, prefix: str = "test") -> dict[str, float]:
    """Mean and lower-tail CVaRs of per-task mean returns (higher is better)."""
    out = {f"{prefix}_mean": float(per_task.mean())}
    for alpha in ALPHAS:
        out[f"{prefix}_cvar{alpha}"] = cvar(per_task, alpha, returns=True)
    out[f"{prefix}_min"] = float(per_task.min())
    out[f"{prefix}_std"] = float(per_task.std())
    return out


class DRBenchmark(Benchmark):
    """A TD3 domain-randomisation benchmark; subclasses fix the env and its DR settings."""

    env_id: str
    paper_env_id: str
    eval_every_steps: int
    mpts_pool_ratio: float
    pdts_gamma: float
    ood_tasks: tuple[float, ...] = ()

    def sampler_config(self, method: str) -> dict[str, Any]:
        mpts = {"gamma0": 1.0, "gamma1": 5.0, "num_samples": 50}
        diverse = {"gamma": self.pdts_gamma, "objective": "min", "distance_coords": "unit"}
        return {
            "erm": {},
            "drm": {"alpha": 0.5},
            "gdrm": {"eta": 0.01},
            "mpts": _model_based({"pool_ratio": self.mpts_pool_ratio, "random_fraction": 0.5,
                                  **mpts}),
            "pdts": _model_based({"pool_ratio": 64.0, **diverse}),
            "mpts+p": _model_based({"pool_ratio": 64.0}),
            "mpts+d": _model_based({"pool_ratio": 64.0, **mpts, **diverse}),
        }[method]

    def default_config(self, method: str, preset: str) -> dict[str, Any]:
        model_based = method in ("mpts", "pdts", "mpts+p", "mpts+d")
        td3 = dict(_TD3)
        if preset == "paper":
            td3["gradient_steps"] = 10  # one update per stored transition with 10 envs
        return {
            "env_id": self.paper_env_id if preset == "paper" else self.env_id,
            "total_steps": 2_000_000,
            "budget_counts": "trained",
            "eval_every_steps": self.eval_every_steps,
            "eval_episodes": 5,
            "validation_tasks": 100,
            "validation_seed": VALIDATION_SEED,
            "eval_parallel": 50,
            "ood_eval": bool(self.ood_tasks),
            "ood_tasks": list(self.ood_tasks),
            "n_envs": 10,
            "vec_env": "dummy",
            "max_episode_steps": None,
            "batch_size": 100 if model_based else 10,
            "warmup_fraction": 0.1 if model_based else 0.0,
            "log_every_steps": 10_000,
            "td3": td3,
            "sampler": self.sampler_config(method),
        }

    def run(self, config: dict[str, Any], run_dir: RunDir, *, resume: bool = False,
            progress: Progress | None = None) -> dict[str, Any]:
        checkpoint = run_dir.start(config, resume=resume)
        return _DRRun(config, run_dir, checkpoint, progress).loop()


class LunarLanderDRBenchmark(DRBenchmark):
    name = "lunarlander-dr-v0"
    env_id = "pdts/LunarLanderDR-v0"
    paper_env_id = "pdts/LunarLanderDR-authors-v0"
    eval_every_steps = 50_000
    mpts_pool_ratio = 2.5
    pdts_gamma = 8.0
    ood_tasks = tuple(float(p) for p in range(1, 24))


class PusherDRBenchmark(DRBenchmark):
    name = "pusher-dr-v0"
    env_id = paper_env_id = "pdts/PusherDR-v0"
    eval_every_steps = 25_000
    mpts_pool_ratio = 5.0
    pdts_gamma = 0.05


class ErgoReacherDRBenchmark(DRBenchmark):
    name = "ergoreacher-dr-v0"
    env_id = paper_env_id = "pdts/ErgoReacherDR-v0"
    eval_every_steps = 25_000
    mpts_pool_ratio = 25.0
    pdts_gamma = 1.0


def make_dr_env(env_id: str, max_episode_steps: int | None = None, **kwargs: Any) -> Any:
    """`gymnasium.make(env_id)` with the pdts envs registered (picklable for SubprocVecEnv)."""
    import gymnasium

    from pdts.envs import register_envs

    register_envs()
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = int(max_episode_steps)
    return gymnasium.make(env_id, **kwargs)


def _int_seed(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1)[0] % (2**31 - 1))


class _DRRun:
    """One DR run; its state is the SB3 model, the callback and the counters below."""

    def __init__(self, cfg: dict[str, Any], run_dir: RunDir, checkpoint: dict[str, Any] | None,
                 progress: Progress | None) -> None:
        try:
            import gymnasium  # noqa: F401
            from stable_baselines3 import TD3
            from stable_baselines3.common.noise import NormalActionNoise
            from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

            from pdts.envs import register_envs
            from pdts.integrations.sb3 import (
                TaskReplayBuffer,
                TaskSamplingCallback,
                make_task_vec_env,
            )
        except ImportError as exc:  # pragma: no cover
            raise MissingDependencyError(
                "the DR benchmarks need gymnasium[box2d,mujoco] and stable-baselines3: "
                "pip install 'pdts[gym]'"
            ) from exc
        torch.set_num_threads(1)
        register_envs()
        self._TD3 = TD3
        self.cfg, self.run_dir, self.progress = cfg, run_dir, progress
        if cfg["budget_counts"] not in ("trained", "total"):
            raise InputDataError(
                f"`budget_counts` must be 'trained' or 'total'; got {cfg['budget_counts']!r}"
            )
        td3 = cfg["td3"]
        n_envs = int(cfg["n_envs"])
        total = int(cfg["total_steps"])
        s_sampler, s_feeder, s_model, s_env = spawn(int(cfg["seed"]), 4)
        probe = self._make_env()
        self.space = probe.unwrapped.task_space
        probe.close()
        sampler = make_sampler(cfg["method"], self.space, batch_size=cfg["batch_size"],
                               seed=s_sampler, **cfg["sampler"])
        self.env_seed = _int_seed(s_env)
        self.callback = TaskSamplingCallback(
            sampler, learning_starts=int(td3["learning_starts"]),
            updates_per_transition=td3["gradient_steps"] / (td3["train_freq"] * n_envs),
            warmup_steps=round(cfg["warmup_fraction"] * total), seed=s_feeder,
            env_seed=self.env_seed,
        )
        self.callback.feeder.add_listener(self._on_batch)
        vec_cls = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}.get(cfg["vec_env"])
        if vec_cls is None:
            raise InputDataError(f"`vec_env` must be 'dummy' or 'subproc'; got {cfg['vec_env']!r}")
        self.venv = make_task_vec_env(
            functools.partial(make_dr_env, cfg["env_id"], cfg["max_episode_steps"]), n_envs,
            vec_cls)
        act_dim = self.venv.action_space.shape[0]
        buffer_size = td3["buffer_size"] or min(MAX_BUFFER, max(total, 1))
        self.model = TD3(
            "MlpPolicy", self.venv, learning_rate=td3["learning_rate"],
            buffer_size=int(buffer_size), learning_starts=0, batch_size=td3["batch_size"],
            tau=td3["tau"], gamma=td3["gamma"], train_freq=(int(td3["train_freq"]), "step"),
            gradient_steps=int(td3["gradient_steps"]),
            action_noise=NormalActionNoise(np.zeros(act_dim),
                                           td3["action_noise_sigma"] * np.ones(act_dim)),
            replay_buffer_class=TaskReplayBuffer,
            policy_kwargs={"net_arch": list(td3["net_arch"])}, policy_delay=td3["policy_delay"],
            target_policy_noise=td3["target_policy_noise"],
            target_noise_clip=td3["target_noise_clip"], seed=_int_seed(s_model), device="cpu",
            verbose=0,
        )
        n_val = int(cfg["validation_tasks"])
        self.val_tasks = self.space.sample(n_val, numpy_rng(seed_sequence(
            int(cfg["validation_seed"]))))
        self._eval_pools: dict[str, list[Any]] = {}
        self.next_eval = int(cfg["eval_every_steps"])
        self.timers = {"train": 0.0, "eval": 0.0, "ood": 0.0, "checkpoint": 0.0}
        self.recent_returns: deque[float] = deque(maxlen=100)
        self.window_pearson: list[float] = []
        self.last_eval: dict[str, Any] | None = None
        self.last_per_task: list[float] | None = None
        self.resumes = 0
        if checkpoint is not None:
            self._restore(checkpoint)
        self.callback.init_callback(self.model)  # so the step counters read this model's buffer

    # ---------------------------------------------------------------- envs
    def _make_env(self, **kwargs: Any) -> Any:
        return make_dr_env(self.cfg["env_id"], self.cfg["max_episode_steps"], **kwargs)

    @property
    def counter(self) -> int:
        cb = self.callback
        return cb.env_steps_trained if self.cfg["budget_counts"] == "trained" \
            else cb.env_steps_total

    # ---------------------------------------------------------------- state
    def _checkpoint(self) -> None:
        t0 = time.perf_counter()
        model_bytes, buffer_bytes = io.BytesIO(), io.BytesIO()
        self.model.save(model_bytes)
        self.model.save_replay_buffer(buffer_bytes)
        state = {
            "iteration": self.counter, "model": model_bytes.getvalue(),
            "replay_buffer": buffer_bytes.getvalue(), "callback": self.callback.state_dict(),
            "rng": {"numpy": np.random.get_state(), "torch": torch.get_rng_state(),
                    "random": random.getstate()},
            "next_eval": self.next_eval, "recent_returns": list(self.recent_returns),
            "window_pearson": list(self.window_pearson), "last_eval": self.last_eval,
            "last_per_task": self.last_per_task, "resumes": self.resumes,
            "timers": {**self.timers,
                       "checkpoint": self.timers["checkpoint"] + time.perf_counter() - t0},
        }
        self.run_dir.save_checkpoint(state)
        self.timers["checkpoint"] = state["timers"]["checkpoint"]

    def _restore(self, state: dict[str, Any]) -> None:
        self.model = self._TD3.load(io.BytesIO(state["model"]), env=self.venv, device="cpu")
        self.model.load_replay_buffer(io.BytesIO(state["replay_buffer"]))
        self.callback.load_state_dict(state["callback"])
        self.resumes = int(state["resumes"]) + 1
        self.callback.env_seed = self.env_seed + 7919 * self.resumes  # fresh episode seeds
        np.random.set_state(state["rng"]["numpy"])
        torch.set_rng_state(state["rng"]["torch"])
        random.setstate(state["rng"]["random"])
        self.next_eval = int(state["next_eval"])
        self.recent_returns.extend(state["recent_returns"])
        self.window_pearson = list(state["window_pearson"])
        self.last_eval, self.last_per_task = state["last_eval"], state["last_per_task"]
        self.timers = dict(state["timers"])

    # ---------------------------------------------------------------- loop
    def loop(self) -> dict[str, Any]:
        cfg = self.cfg
        total = int(cfg["total_steps"])
        every = int(cfg["eval_every_steps"])
        log_every = int(cfg["log_every_steps"])
        if self.counter == 0 and not any(r.get("kind") == "eval"
                                         for r in self.run_dir.read_metrics()):
            self._evaluate()
        while self.counter < total:
            target = min((self.counter // log_every + 1) * log_every, self.next_eval, total)
            self._advance(target)
            self._log_train()
            if self.counter >= self.next_eval or self.counter >= total:
                self._evaluate()
                self.next_eval = (self.counter // every + 1) * every
                self._checkpoint()
            if self.progress is not None:
                self.progress(min(self.counter, total), total)
        return self._finish()

    def _advance(self, target: int) -> None:
        n_envs = int(self.cfg["n_envs"])
        t0 = time.perf_counter()
        first = True
        while self.counter < target:
            need = target - self.counter
            if not first:  # the trained counter lags (DRM: kept episodes arrive in bursts)
                need = max(need, 20 * n_envs)
            first = False
            need = math.ceil(need / n_envs) * n_envs
            self.model.learn(total_timesteps=need, callback=self.callback,
                             reset_num_timesteps=False, log_interval=None)
        self.timers["train"] += time.perf_counter() - t0

    def _on_batch(self, batch: Any) -> None:
        value = self.callback.sampler.stats.get("pearson")
        if value is not None and math.isfinite(value):
            self.window_pearson.append(float(value))

    def _log_train(self) -> None:
        cb = self.callback
        returns = cb.episode_returns
        self.recent_returns.extend(returns)
        returns.clear()
        record: dict[str, Any] = {
            "iteration": self.counter, "kind": "train",
            "episode_return": (float(np.mean(self.recent_returns)) if self.recent_returns
                               else None),
            "evaluations": cb.sampler.num_evaluations, "tasks_issued": cb.feeder.tasks_issued,
            "episodes": cb.feeder.episodes_finished, "env_steps_total": cb.env_steps_total,
            "env_steps_trained": cb.env_steps_trained,
            "gradient_updates": int(self.model._n_updates),
        }
        if self.window_pearson:
            record["pearson"] = float(np.mean(self.window_pearson))
        self.window_pearson = []
        self.run_dir.log(record)

    # ---------------------------------------------------------------- evaluation
    def _rollouts(self, tasks: np.ndarray, episodes: int, seed0: int, pool: str,
                  **env_kwargs: Any) -> np.ndarray:
        """Mean return per task over `episodes` deterministic episodes (batched over envs)."""
        size = max(1, int(self.cfg["eval_parallel"]))
        envs = self._eval_pools.setdefault(pool, [])
        jobs = [(j, e) for j in range(tasks.shape[0]) for e in range(episodes)]
        while len(envs) < min(size, len(jobs)):
            envs.append(self._make_env(**env_kwargs))
        returns = np.zeros((tasks.shape[0], episodes))
        for start in range(0, len(jobs), size):
            group = jobs[start:start + size]
            obs = np.stack([
                np.asarray(envs[k].reset(seed=seed0 + j * episodes + e,
                                         options={"task": tasks[j]})[0])
                for k, (j, e) in enumerate(group)
            ])
            active = np.ones(len(group), dtype=bool)
            acc = np.zeros(len(group))
            while active.any():
                idx = np.flatnonzero(active)
                actions, _ = self.model.predict(obs[idx], deterministic=True)
                for a, k in zip(actions, idx):
                    o, r, terminated, truncated, _ = envs[k].step(a)
                    obs[k] = o
                    acc[k] += float(r)
                    if terminated or truncated:
                        active[k] = False
            for k, (j, e) in enumerate(group):
                returns[j, e] = acc[k]
        return returns.mean(axis=1)

    def _evaluate(self) -> None:
        t0 = time.perf_counter()
        per_task = self._rollouts(self.val_tasks, int(self.cfg["eval_episodes"]),
                                  EVAL_EPISODE_SEED, "val")
        self.timers["eval"] += time.perf_counter() - t0
        cb = self.callback
        record = {"iteration": self.counter, "kind": "eval",
                  "env_steps_total": cb.env_steps_total, "env_steps_trained": cb.env_steps_trained,
                  **summarise(per_task)}
        self.run_dir.log(record)
        self.last_eval, self.last_per_task = record, per_task.tolist()

    def _finish(self) -> dict[str, Any]:
        cfg = self.cfg
        cb = self.callback
        result: dict[str, Any] = {
            "benchmark": cfg["benchmark"], "method": cfg["method"],
            "label": cfg.get("label", cfg["method"]), "seed": cfg["seed"],
            "final": self.last_eval, "final_test_per_task": self.last_per_task,
            "higher_is_better": True, "env_steps_total": cb.env_steps_total,
            "env_steps_trained": cb.env_steps_trained, "budget_counts": cfg["budget_counts"],
            "evaluations": cb.sampler.num_evaluations, "tasks_issued": cb.feeder.tasks_issued,
            "episodes": cb.feeder.episodes_finished,
            "gradient_updates": int(self.model._n_updates), "selected": None,
        }
        if cfg["ood_eval"] and cfg["ood_tasks"]:
            t0 = time.perf_counter()
            powers = np.asarray(cfg["ood_tasks"], dtype=np.float64)
            per = self._rollouts(powers[:, None], int(cfg["eval_episodes"]), OOD_EPISODE_SEED,
                                 "ood", task_low=float(powers.min()),
                                 task_high=float(powers.max()))
            self.timers["ood"] += time.perf_counter() - t0
            result["ood"] = {"main_engine_power": powers.tolist(), "mean_return": per.tolist()}
        train_s = self.timers["train"]
        result["timing"] = {
            **{f"{k}_s": v for k, v in self.timers.items()},
            "env_steps_per_s": cb.env_steps_total / train_s if train_s > 0 else None,
            "resumes": self.resumes,
        }
        for pool in self._eval_pools.values():
            for env in pool:
                env.close()
        self.venv.close()
        self.run_dir.finish(result)
        return result
