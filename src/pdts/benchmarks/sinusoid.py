"""Sinusoid regression with MAML (paper App. C.1 and D; official-code-notes.md Sec. 6.1).

Tasks `y = a sin(x + b)`, `a in [0.1, 5]`, `b in [0, pi]`; 10-shot support and query sets; a
1-40-40-1 ReLU net meta-trained by first-order MAML. The risk of a task is its query MSE after
adaptation, divided by 10 (the authors' label). Every method goes through the sampler API.

Presets:

- ``paper``: the authors' protocol. The training-data stream is the same for every seed (their
  code reseeds NumPy with fixed values; here the candidate pools still follow the seed), and the
  checkpoint is selected on the test set itself.
- ``default`` (ours): independent random streams for candidates, training data and the model,
  all derived from the run seed, and checkpoint selection on a separate validation set of 1000
  tasks. The test set (1000 tasks, fixed supports) is the same for every run.

Everything else (MAML settings, pools, risk-learner settings, B = 16, 20000 iterations, test
every 500) is the authors' in both presets.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import torch

from pdts.benchmarks.base import Benchmark, Progress
from pdts.benchmarks.sinusoid_tasks import (
    SINUSOID_SPACE, TEST_SEED, evaluate_mse, make_eval_set, sample_batch, sinusoid_net,
)
from pdts.integrations.maml import MAML
from pdts.metrics import cvar
from pdts.runs import RunDir
from pdts.samplers import make_sampler
from pdts.seeding import spawn, torch_generator

VALIDATION_SEED = 2_000_000
ALPHAS = (0.5, 0.7, 0.9)
_RISK_LEARNER = {"lr": 5e-4, "beta": 1.0, "z_samples": 20, "reconstruction": "mc_mean_sum",
                 "steps_per_update": 1, "label_norm": "none"}

SAMPLERS: dict[str, dict[str, Any]] = {
    "erm": {},
    "drm": {"alpha": 0.5},                      # evaluates 32, trains on the worst 16
    "gdrm": {"eta": 1.0},                       # paper preset: the authors' 0.001 (see below)
    "mpts": {"pool_size": 32, "gamma0": 1.0, "gamma1": 3.0, "num_samples": 20},
    "pdts": {"pool_size": 512, "gamma": 1.0, "objective": "sum", "distance_coords": "raw"},
    "mpts+p": {"pool_size": 512},
    "mpts+d": {"pool_size": 512, "gamma": 1.0, "objective": "sum", "distance_coords": "raw",
               "gamma0": 1.0, "gamma1": 3.0, "num_samples": 20},
}


def summarise(per_task: np.ndarray, prefix: str) -> dict[str, float]:
    out = {f"{prefix}_mean": float(per_task.mean())}
    for alpha in ALPHAS:
        out[f"{prefix}_cvar{alpha}"] = cvar(per_task, alpha)
    return out


class SinusoidBenchmark(Benchmark):
    name = "sinusoid-v0"

    def default_config(self, method: str, preset: str) -> dict[str, Any]:
        sampler = dict(SAMPLERS[method])
        if method == "gdrm" and preset == "paper":
            # the authors' temperature; on labels of about 0-2 it makes every weight ~1 (= ERM)
            sampler["eta"] = 0.001
        if method in ("mpts", "pdts", "mpts+p", "mpts+d"):
            sampler.update(model_inputs="raw", risk_learner=dict(_RISK_LEARNER))
        return {
            "iterations": 20000,
            "batch_size": 16,
            "k_support": 10,
            "k_query": 10,
            "hidden": [40, 40],
            "inner_lr": 0.001,
            "inner_steps": 1,
            "first_order": True,
            "outer_lr": 0.001,
            "risk_scale": 0.1,
            "eval_every": 500,
            "test_tasks": 1000,
            "validation_tasks": 0 if preset == "paper" else 1000,
            "eval_steps": 10,
            "eval_lr": 0.001,
            "eval_points": 1000,
            "selection_metric": "mean",      # "mean" or "cvar0.5" (the authors' two options)
            "shared_data_stream": preset == "paper",
            "log_every": 100,
            "histogram_bins": 24,
            "sampler": sampler,
        }

    def run(self, config: dict[str, Any], run_dir: RunDir, *, resume: bool = False,
            progress: Progress | None = None) -> dict[str, Any]:
        checkpoint = run_dir.start(config, resume=resume)
        return _Run(config, run_dir, checkpoint, progress).loop()


class _Run:
    """One sinusoid run; all its state lives here so checkpoints are one dict."""

    def __init__(self, cfg: dict[str, Any], run_dir: RunDir, checkpoint: dict[str, Any] | None,
                 progress: Progress | None) -> None:
        self.cfg, self.run_dir, self.progress = cfg, run_dir, progress
        seed = int(cfg["seed"])
        s_sampler, s_data, s_model = spawn(seed, 3)
        if cfg["shared_data_stream"]:
            s_data = spawn(0, 3)[1]  # the authors' data stream does not depend on the seed
        self.sampler = make_sampler(cfg["method"], SINUSOID_SPACE, batch_size=cfg["batch_size"],
                                    seed=s_sampler, **cfg["sampler"])
        self.data_gen = torch_generator(s_data)
        with torch.random.fork_rng(devices=[]):  # default init, but from this run's seed only
            torch.manual_seed(int(s_model.generate_state(1)[0]))
            self.net = sinusoid_net(tuple(cfg["hidden"]))
        self.maml = MAML(self.net, cfg["inner_lr"], cfg["inner_steps"], cfg["first_order"])
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=cfg["outer_lr"])
        self.test_set = make_eval_set(cfg["test_tasks"], cfg["k_support"], seed=TEST_SEED)
        self.val_set = (make_eval_set(cfg["validation_tasks"], cfg["k_support"],
                                      seed=VALIDATION_SEED)
                        if cfg["validation_tasks"] else None)
        bins = cfg["histogram_bins"]
        self.iteration = 0
        self.hist = np.zeros((2, bins, bins))  # selected tasks in (a, b): first / second half
        self.timers = {"maml": 0.0, "sampler": 0.0, "eval": 0.0}
        self.best: dict[str, Any] | None = None
        self.last_test: list[float] = []  # per-task test MSE of the latest evaluation
        self.window: dict[str, list[float]] = {"loss": [], "pearson": []}
        if checkpoint is not None:
            self._restore(checkpoint)

    # ---------------------------------------------------------------- state
    def _state(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration, "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(), "sampler": self.sampler.state_dict(),
            "data_gen": self.data_gen.get_state(), "hist": self.hist.copy(),
            "timers": dict(self.timers), "best": self.best, "last_test": list(self.last_test),
            "window": {k: list(v) for k, v in self.window.items()},
        }

    def _restore(self, state: dict[str, Any]) -> None:
        self.iteration = int(state["iteration"])
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.sampler.load_state_dict(state["sampler"])
        self.data_gen.set_state(state["data_gen"])
        self.hist, self.timers, self.best = state["hist"], state["timers"], state["best"]
        self.last_test = list(state.get("last_test", []))
        self.window = {k: list(v) for k, v in state["window"].items()}

    # ---------------------------------------------------------------- loop
    def loop(self) -> dict[str, Any]:
        cfg = self.cfg
        total = cfg["iterations"]
        if self.iteration == 0:
            self._evaluate()
        while self.iteration < total:
            self._step()
            self.iteration += 1
            if self.iteration % cfg["log_every"] == 0:
                self._log_train()
            if self.iteration % cfg["eval_every"] == 0 or self.iteration == total:
                self._evaluate()
                self.run_dir.save_checkpoint(self._state())
            if self.progress is not None:
                self.progress(self.iteration, total)
        return self._finish()

    def _step(self) -> None:
        cfg = self.cfg
        t0 = time.perf_counter()
        tasks = self.sampler.sample()
        t1 = time.perf_counter()
        x_s, y_s, x_q, y_q = sample_batch(tasks, cfg["k_support"], cfg["k_query"], self.data_gen)
        self.optimizer.zero_grad()
        losses = self.maml.query_losses(None, x_s, y_s, x_q, y_q)
        t2 = time.perf_counter()
        weights = self.sampler.update(tasks, losses.detach().double().numpy() * cfg["risk_scale"])
        t3 = time.perf_counter()
        (torch.as_tensor(weights, dtype=losses.dtype) * losses).sum().backward()
        self.optimizer.step()
        t4 = time.perf_counter()
        self.timers["sampler"] += (t1 - t0) + (t3 - t2)
        self.timers["maml"] += (t2 - t1) + (t4 - t3)
        trained = tasks[weights > 0]
        half = int(self.iteration >= cfg["iterations"] // 2)
        bins = cfg["histogram_bins"]
        unit = SINUSOID_SPACE.to_unit(trained)
        idx = np.minimum((unit * bins).astype(int), bins - 1)
        np.add.at(self.hist[half], (idx[:, 0], idx[:, 1]), 1)
        self.window["loss"].append(float(losses.detach().mean()))
        if "pearson" in self.sampler.stats and math.isfinite(self.sampler.stats["pearson"]):
            self.window["pearson"].append(self.sampler.stats["pearson"])

    def _log_train(self) -> None:
        record = {"iteration": self.iteration, "kind": "train",
                  "query_loss": float(np.mean(self.window["loss"])),
                  "evaluations": self.sampler.num_evaluations}
        if self.window["pearson"]:
            record["pearson"] = float(np.mean(self.window["pearson"]))
        self.run_dir.log(record)
        self.window = {"loss": [], "pearson": []}

    def _evaluate(self) -> None:
        cfg = self.cfg
        t0 = time.perf_counter()
        kwargs = dict(steps=cfg["eval_steps"], lr=cfg["eval_lr"], n_points=cfg["eval_points"])
        test = evaluate_mse(self.maml, self.test_set, **kwargs)
        record = {"iteration": self.iteration, "kind": "eval", **summarise(test, "test")}
        if self.val_set is not None:
            record.update(summarise(evaluate_mse(self.maml, self.val_set, **kwargs), "val"))
        self.timers["eval"] += time.perf_counter() - t0
        self.last_test = test.tolist()
        self.run_dir.log(record)
        # model selection: validation set if there is one, else (the authors) the test set
        source = "val" if self.val_set is not None else "test"
        metric = f"{source}_{cfg['selection_metric']}"
        if self.best is None or record[metric] < self.best["score"]:
            self.best = {"score": record[metric], "metric": metric, "iteration": self.iteration,
                         "metrics": record, "test_per_task": test.tolist()}

    def _finish(self) -> dict[str, Any]:
        final = self.run_dir.read_metrics()
        last_eval = [r for r in final if r.get("kind") == "eval"][-1]
        n = max(1, self.cfg["iterations"])
        result = {
            "benchmark": self.cfg["benchmark"], "method": self.cfg["method"],
            "label": self.cfg.get("label", self.cfg["method"]), "seed": self.cfg["seed"],
            "final": last_eval, "final_test_per_task": self.last_test,
            "selected": self.best, "evaluations": self.sampler.num_evaluations,
            "iterations": self.cfg["iterations"],
            "timing": {**{f"{k}_s": v for k, v in self.timers.items()},
                       **{f"{k}_ms_per_iteration": 1e3 * v / n for k, v in self.timers.items()}},
            "selected_task_histogram": self.hist.tolist(),
        }
        self.run_dir.finish(result)
        return result
