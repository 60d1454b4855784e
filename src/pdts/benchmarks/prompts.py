"""Prompt selection for GRPO-style RL fine-tuning, on a simulated policy (`prompt_sim`).

Each step the sampler proposes `batch_size` prompts of a pool (an `IndexedSpace` whose
features are the prompts' embeddings), each gets `group_size` rollouts, the policy takes one
GRPO step on the groups, and the sampler is told each prompt's successes. The budget unit is
the rollout, so a method that generates and discards (DAPO's dynamic sampling, `dapo`) pays
for what it discards. Methods: `erm` (uniform), `dapo`, `mopps`, `pdts-prompts`, and any other
sampler (its risks are failure rates).

Reported: held-out success probability per prompt (`test`), the training pool's mean success
(`train_accuracy`, every step) and the rollouts until it first reaches `target_accuracy`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from pdts.benchmarks.base import Benchmark
from pdts.benchmarks.prompt_sim import PromptPopulation, SimulatedPolicy, make_population
from pdts.experiments import Evaluation, Metric, RunConfig, Schedule, setting
from pdts.samplers import available_samplers, make_sampler
from pdts.samplers.registry import available_success_samplers
from pdts.seeding import numpy_rng, spawn
from pdts.spaces import IndexedSpace, TaskSpace

# the population (prompts, difficulties) is the same for every run and seed, like a data set;
# seeds change the policy's features, the rollouts and the sampler
POPULATION_SEED = 20251217


@dataclasses.dataclass(frozen=True)
class PromptsConfig(RunConfig):
    rollouts: int = setting(102400, "rollouts (the budget)", minimum=1)
    batch_size: int = setting(32, "prompts per GRPO step B", minimum=1)
    group_size: int = setting(8, "rollouts per prompt G", minimum=2)
    prompts: int = setting(4000, "training prompts", minimum=1)
    held_out: int = setting(1000, "held-out prompts", minimum=1)
    topics: int = setting(16, "topics (clusters of embeddings)", minimum=1)
    embedding_dim: int = setting(8, "embedding dimension", minimum=1)
    transfer_lengthscale: float = setting(0.15, "embedding distance over which learning "
                                          "transfers (RBF width)", above=0)
    shared_lr: float = setting(0.05, "log-odds an identical prompt gains per unit of group "
                               "reward std", minimum=0)
    own_lr: float = setting(0.5, "log-odds the trained prompt gains per unit of group reward "
                            "std", minimum=0)
    target_accuracy: float = setting(0.55, "training accuracy whose first crossing is "
                                     "reported (rollouts to target)", above=0, below=1)
    max_rounds: int = setting(8, "dynamic sampling: generation rounds per step at most", minimum=1)
    eval_every: int = setting(12800, "rollouts between evaluations", minimum=1)
    log_every: int = setting(6400, "rollouts between train records", minimum=1)


class PromptsBenchmark(Benchmark):
    name = "prompts-v0"
    config_class = PromptsConfig
    budget_field = "rollouts"

    def methods(self) -> list[str]:
        return available_samplers() + available_success_samplers()

    def preset_values(self, method: str, preset: str) -> dict[str, Any]:
        # no paper protocol exists for this benchmark: every preset is the library's defaults
        return {"sampler": {}}

    def task_space(self, config: RunConfig) -> TaskSpace:
        return _space(_population(config))

    def experiment(self, config: PromptsConfig) -> PromptsExperiment:  # type: ignore[override]
        return PromptsExperiment(config)


def _population(cfg: Any) -> PromptPopulation:
    return make_population(cfg.prompts, cfg.held_out, topics=cfg.topics, dim=cfg.embedding_dim,
                           seed=POPULATION_SEED)


def _space(population: PromptPopulation) -> IndexedSpace:
    return IndexedSpace(population.train_embeddings.shape[0],
                        features=population.train_embeddings, name="prompt")


class PromptsExperiment:
    """One simulated GRPO run; the budget unit is the rollout."""

    metric = Metric("held-out success", higher_is_better=True, split="test")
    selection = None

    def __init__(self, cfg: PromptsConfig) -> None:
        self.cfg = cfg
        self.schedule = Schedule(cfg.rollouts, cfg.eval_every, cfg.log_every)
        s_sampler, s_policy, s_rollouts = spawn(cfg.seed, 3)
        self.population = _population(cfg)
        self.space = _space(self.population)
        self.policy = SimulatedPolicy(self.population, seed=s_policy,
                                      transfer_lengthscale=cfg.transfer_lengthscale,
                                      shared_lr=cfg.shared_lr, own_lr=cfg.own_lr)
        self.sampler = make_sampler(cfg.method, self.space, batch_size=cfg.batch_size,
                                    seed=s_sampler, **cfg.sampler)
        self.fills_batch = getattr(self.sampler, "fills_batch", False)
        self.rng = numpy_rng(s_rollouts)
        self.rollouts = 0
        self.steps = 0
        self.to_target: dict[str, int] | None = None
        self.curve: list[list[float]] = []  # (rollouts, steps, train accuracy) after each step
        self.parts = {"sampler": 0.0, "simulator": 0.0}
        self.window: dict[str, list[float]] = {"informative": [], "batch_success": []}

    def counter(self) -> int:
        return self.rollouts

    def train(self, until: int) -> None:
        while self.rollouts < until:
            self._step()

    def _step(self) -> None:
        cfg = self.cfg
        ids, successes, generated, informative = self._generate()
        t0 = time.perf_counter()
        if ids.size:
            self.policy.train(ids, successes, cfg.group_size)
        self.steps += 1
        accuracy = float(self.policy.train_success().mean())
        self.parts["simulator"] += time.perf_counter() - t0
        self.curve.append([float(self.rollouts), float(self.steps), accuracy])
        if self.to_target is None and accuracy >= cfg.target_accuracy:
            self.to_target = {"rollouts": self.rollouts, "steps": self.steps}
        self.window["informative"].append(informative / max(generated, 1))
        if ids.size:
            self.window["batch_success"].append(float(successes.mean() / cfg.group_size))

    def _generate(self) -> tuple[np.ndarray, np.ndarray, int, int]:
        """Prompts and successes to train on, groups generated, and informative groups."""
        cfg = self.cfg
        kept_ids, kept_successes, generated, informative = [], [], 0, 0
        for _ in range(cfg.max_rounds if self.fills_batch else 1):
            t0 = time.perf_counter()
            tasks = self.sampler.sample()
            t1 = time.perf_counter()
            ids = tasks[:, 0].astype(np.int64)
            successes = self.policy.rollouts(ids, cfg.group_size, self.rng)
            self.rollouts += ids.size * cfg.group_size
            generated += ids.size
            informative += int(np.count_nonzero((successes > 0) & (successes < cfg.group_size)))
            t2 = time.perf_counter()
            weights = _feed_back(self.sampler, tasks, successes, cfg.group_size)
            self.parts["sampler"] += (t1 - t0) + (time.perf_counter() - t2)
            self.parts["simulator"] += t2 - t1
            keep = weights > 0
            kept_ids.append(ids[keep])
            kept_successes.append(successes[keep])
            if not self.fills_batch or sum(map(len, kept_ids)) >= cfg.batch_size:
                break
        ids = np.concatenate(kept_ids)[:cfg.batch_size]  # DAPO trains on exactly B groups
        successes = np.concatenate(kept_successes)[:cfg.batch_size]
        return ids, successes, generated, informative

    def train_record(self) -> dict[str, Any]:
        record = {"steps": self.steps, "train_accuracy": self.curve[-1][2] if self.curve else
                  float(self.policy.train_success().mean()),
                  "informative_fraction": float(np.mean(self.window["informative"] or [0.0])),
                  "evaluations": self.sampler.num_evaluations}
        if self.window["batch_success"]:
            record["batch_success"] = float(np.mean(self.window["batch_success"]))
        self.window = {"informative": [], "batch_success": []}
        return record

    def evaluate(self) -> Evaluation:
        train = self.policy.train_success()
        return Evaluation({"test": self.policy.test_success()},
                          extra={"train_accuracy": float(train.mean()), "steps": self.steps})

    def finish(self) -> dict[str, Any]:
        return {"evaluations": self.sampler.num_evaluations,
                "extra": {"to_target": self.to_target, "target_accuracy":
                          self.cfg.target_accuracy, "steps": self.steps,
                          "curve": self.curve}}

    def metadata(self) -> dict[str, Any]:
        return {"metric": dataclasses.asdict(self.metric), "budget_unit": "rollout",
                "task_space": self.space.to_config(), "axis_names": list(self.space.names),
                "ood": None, "histogram": None}

    def timers(self) -> dict[str, float]:
        return dict(self.parts)

    def state_dict(self) -> dict[str, Any]:
        return {"rollouts": self.rollouts, "steps": self.steps, "to_target": self.to_target,
                "curve": [list(c) for c in self.curve], "policy": self.policy.state_dict(),
                "sampler": self.sampler.state_dict(), "rng": self.rng.bit_generator.state,
                "parts": dict(self.parts),
                "window": {k: list(v) for k, v in self.window.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        self.sampler.load_state_dict(state["sampler"])
        self.rng.bit_generator.state = state["rng"]
        self.rollouts, self.steps = int(state["rollouts"]), int(state["steps"])
        self.to_target = state["to_target"]
        self.curve = [list(c) for c in state["curve"]]
        self.parts = dict(state["parts"])
        self.window = {k: list(v) for k, v in state["window"].items()}

    def close(self) -> None:
        """Nothing to release."""


def _feed_back(sampler: Any, tasks: np.ndarray, successes: np.ndarray, group: int) -> np.ndarray:
    """Counts to a success-rate sampler, failure rates (one risk per group) to any other."""
    trials = np.full(successes.shape[0], float(group))
    if hasattr(sampler, "update_counts"):
        return sampler.update_counts(tasks, successes, trials)
    return sampler.update(tasks, 1.0 - successes / trials)

