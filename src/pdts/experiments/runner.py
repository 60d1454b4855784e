"""The one experiment loop: budget schedule, logging, checkpoints, resume, timers, result.

An `Experiment` knows how to train up to a budget counter, how to evaluate, and how to save
and restore its state. `run` does everything else, the same way for every benchmark:

- evaluation at counter 0, then whenever the counter reaches the next multiple of
  `eval_every`, after every unit of the last `dense_tail` units of the budget, and at the end
  of the budget; a checkpoint after each evaluation;
- a train record whenever the counter reaches the next multiple of `log_every`;
- model selection on the experiment's `selection` key (direction from its metric);
- the result of contract 3 (`docs/architecture.md`), written by `RunDir.finish`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable, Protocol

import numpy as np

from pdts.experiments.summary import summarise
from pdts.provenance import provenance
from pdts.runs import RunDir

Progress = Callable[[int, int], None]  # (budget used, budget in total)


@dataclasses.dataclass(frozen=True)
class Metric:
    """The per-task metric reported for a benchmark, and which split is the reported one."""

    name: str
    higher_is_better: bool
    split: str = "test"


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Budget and the evaluation/log periods, all in the experiment's budget unit.

    `dense_tail` adds an evaluation after each of the budget's last `dense_tail` units, so that
    a final score can average several evaluations (the paper's Meta-RL numbers average the
    meta-tests of the last 10 iterations); 0 keeps the regular schedule alone.
    """

    budget: int
    eval_every: int
    log_every: int
    dense_tail: int = 0

    def next_eval(self, counter: int) -> int:
        """The counter at which the evaluation after `counter` is due."""
        regular = (counter // self.eval_every + 1) * self.eval_every
        if not self.dense_tail:
            return regular
        return min(regular, max(counter + 1, self.budget - self.dense_tail + 1))


@dataclasses.dataclass
class Evaluation:
    """Per-task metric values for each split, plus extra numbers for the eval record."""

    per_task: dict[str, np.ndarray]
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)


class Experiment(Protocol):
    """What `run` needs from a benchmark's experiment.

    Attributes:
        schedule: the budget and the evaluation and log periods.
        metric: the reported metric; `metric.split` must be a key of `Evaluation.per_task`.
        selection: the eval-record key used for model selection (e.g. "val_mean"), or None.
        sampler: optional; a `TaskSampler` whose `describe()` goes into the result.
    """

    schedule: Schedule
    metric: Metric
    selection: str | None

    def counter(self) -> int:
        """Budget used so far (iterations, environment steps, ...)."""

    def train(self, until: int) -> None:
        """Train until `counter() >= until` (it may overshoot by the experiment's granularity)."""

    def train_record(self) -> dict[str, Any]:
        """Numbers for the train record since the last call (then forget them)."""

    def evaluate(self) -> Evaluation:
        """Evaluate the current model; must not change the training streams."""

    def finish(self) -> dict[str, Any]:
        """After the final evaluation: `{"evaluations": int, "extra": {...}}` for the result."""

    def metadata(self) -> dict[str, Any]:
        """The result's `metadata` block (contract 3) except `pearson`, which `run` fills."""

    def timers(self) -> dict[str, float]:
        """Seconds spent in parts finer than the runner's train/eval/checkpoint split."""

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def close(self) -> None: ...


def run(build: Callable[[], Experiment], config: dict[str, Any], run_dir: RunDir, *,
        resume: bool = False, progress: Progress | None = None,
        upgrade: Callable[[Any], Any] | None = None) -> dict[str, Any]:
    """Run `build()` to the end of its budget in `run_dir` (continuing its checkpoint if
    `resume`) and return the result that was written. `upgrade`: see `RunDir.start`."""
    checkpoint = run_dir.start(config, resume=resume, upgrade=upgrade)
    # read the checkout now (cached for the process): a run of hours ends on the code it
    # imported, however far the checkout has moved on by the time the result is written
    provenance()
    experiment = build()
    try:
        loop = _Loop(experiment, config, run_dir, progress)
        if checkpoint is not None:
            loop.restore(checkpoint)
        return loop.run()
    finally:
        experiment.close()


class IterationCounted:
    """Mixin for an experiment whose budget counter is its iteration count: `train` calls
    `_step()` (one iteration) until `iteration` reaches the target. Subclasses set
    `self.iteration = 0` and implement `_step`."""

    iteration: int

    def counter(self) -> int:
        return self.iteration

    def train(self, until: int) -> None:
        while self.iteration < until:
            self._step()
            self.iteration += 1

    def _step(self) -> None:
        raise NotImplementedError


class _Loop:
    def __init__(self, experiment: Experiment, config: dict[str, Any], run_dir: RunDir,
                 progress: Progress | None) -> None:
        self.exp, self.config, self.run_dir, self.progress = experiment, config, run_dir, progress
        self.schedule = experiment.schedule
        self.next_eval = self.schedule.next_eval(0)
        self.best: dict[str, Any] | None = None
        self.last_eval: dict[str, Any] | None = None
        self.last_per_task: list[float] = []
        self.timers = {"train": 0.0, "eval": 0.0, "checkpoint": 0.0}
        self.resumes = 0
        self.restored = False
        self.extensions: list[dict[str, int]] = []  # budgets this run was lengthened from/to

    def state_dict(self) -> dict[str, Any]:
        return {"next_eval": self.next_eval, "best": self.best, "last_eval": self.last_eval,
                "last_per_task": list(self.last_per_task), "timers": dict(self.timers),
                "resumes": self.resumes, "extensions": list(self.extensions)}

    def restore(self, checkpoint: dict[str, Any]) -> None:
        self.exp.load_state_dict(checkpoint["experiment"])
        state = checkpoint["runner"]
        self.next_eval = int(state["next_eval"])
        self.best, self.last_eval = state["best"], state["last_eval"]
        self.last_per_task = list(state["last_per_task"])
        self.timers = dict(state["timers"])
        self.resumes = int(state["resumes"]) + 1
        self.restored = True
        self.extensions = list(state.get("extensions", []))
        if self.extensions:  # the stored one was computed for a shorter budget
            self.next_eval = self.schedule.next_eval(self.exp.counter())

    def run(self) -> dict[str, Any]:
        exp, sched = self.exp, self.schedule
        if not self.restored:
            # a run cut before its first checkpoint restarts from scratch; its iteration-0
            # evaluation (same model, same numbers) may already be on disk
            logged = any(r.get("kind") == "eval" and r.get("iteration") == 0
                         for r in self.run_dir.read_metrics())
            self._evaluate(log=not logged)
        while exp.counter() < sched.budget:
            next_log = (exp.counter() // sched.log_every + 1) * sched.log_every
            t0 = time.perf_counter()
            exp.train(min(next_log, self.next_eval, sched.budget))
            self.timers["train"] += time.perf_counter() - t0
            counter = exp.counter()
            if counter >= next_log:
                self.run_dir.log({"iteration": counter, "kind": "train", **exp.train_record()})
            if counter >= self.next_eval or counter >= sched.budget:
                self._evaluate()
                self.next_eval = sched.next_eval(counter)
                self._checkpoint()
            if self.progress is not None:
                self.progress(min(counter, sched.budget), sched.budget)
        return self._finish()

    def _evaluate(self, log: bool = True) -> None:
        exp = self.exp
        metric = exp.metric
        t0 = time.perf_counter()
        evaluation = exp.evaluate()
        self.timers["eval"] += time.perf_counter() - t0
        record: dict[str, Any] = {"iteration": exp.counter(), "kind": "eval", **evaluation.extra}
        for split, values in evaluation.per_task.items():
            record.update(summarise(values, split, higher_is_better=metric.higher_is_better))
        per_task = [float(v) for v in evaluation.per_task[metric.split]]
        if log:
            self.run_dir.log(record)
        self.last_eval, self.last_per_task = record, per_task
        key = exp.selection
        if key is not None:
            score = record[key]
            better = self.best is None or (score > self.best["score"] if metric.higher_is_better
                                           else score < self.best["score"])
            if better:
                self.best = {"metric": key, "iteration": record["iteration"], "score": score,
                             "metrics": record, "per_task": per_task}

    def _checkpoint(self) -> None:
        t0 = time.perf_counter()
        state = {"iteration": self.exp.counter(), "experiment": self.exp.state_dict(),
                 "runner": self.state_dict()}
        # the checkpoint's own time goes into it, so a resumed run's total is complete
        state["runner"]["timers"]["checkpoint"] += time.perf_counter() - t0
        self.run_dir.save_checkpoint(state)
        self.timers["checkpoint"] = state["runner"]["timers"]["checkpoint"]

    def _finish(self) -> dict[str, Any]:
        cfg, exp = self.config, self.exp
        outcome = exp.finish()
        metadata = exp.metadata()
        metadata["pearson"] = any("pearson" in r for r in self.run_dir.read_metrics()
                                  if r.get("kind") == "train")
        timing = {f"{k}_s": float(v) for k, v in {**self.timers, **exp.timers()}.items()}
        result = {
            "benchmark": cfg["benchmark"], "method": cfg["method"],
            "label": cfg.get("label") or cfg["method"], "seed": cfg["seed"],
            "preset": cfg.get("preset"),
            "final": self.last_eval, "final_per_task": self.last_per_task,
            "selected": self.best, "evaluations": int(outcome["evaluations"]),
            "budget": self.schedule.budget, "resumes": self.resumes, "timing": timing,
            **({"extensions": self.extensions} if self.extensions else {}),
            "metadata": metadata, "extra": outcome.get("extra", {}),
            "provenance": provenance(),
        }
        sampler = getattr(exp, "sampler", None)
        if hasattr(sampler, "describe"):
            result["sampler"] = sampler.describe()  # the settings as resolved, defaults included
        self.run_dir.finish(result)
        return result


__all__ = ["Evaluation", "Experiment", "Metric", "Progress", "Schedule", "run"]
