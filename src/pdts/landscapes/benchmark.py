"""The landscape suite as the `landscapes-v0` benchmark of the shared runner.

    pdts grid landscapes --methods erm pdts --seeds 0 1 --set family=narrow_bump

One run = one family x method x seed, driven by `LandscapeRun` (so a run here and
`run_landscape` with the same seed evaluate the same tasks and end with the same risks). The
reported metric is the TRUE risk of the family's held-out tasks (lower is better); evaluation
records also carry the picked/trained risk ratios, the top-decile hit rate and the risk model's
held-out PCC (`pcc_heldout`). Train records carry `pearson`, the sampler's own correlation of its
prediction with the observed batch risks, as in the other benchmarks. The budget unit is the
iteration (one `update`). There is no paper protocol for synthetic landscapes, so the only preset
is `default` (the library's sampler defaults).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from pdts.benchmarks.base import Benchmark
from pdts.experiments import Evaluation, Metric, RunConfig, Schedule, setting
from pdts.landscapes.families import FAMILY_NAMES, get_family
from pdts.landscapes.harness import MODES, LandscapeRun, build_sampler
from pdts.spaces import Box, TaskSpace


@dataclasses.dataclass(frozen=True)
class LandscapesConfig(RunConfig):
    family: str = setting("two_regions", "landscape family", choices=FAMILY_NAMES)
    iterations: int = setting(200, "sampler updates (the budget)", minimum=1)
    batch_size: int = setting(16, "tasks per iteration B", minimum=1)
    mode: str = setting("learning", "learning: training lowers the risk near trained tasks; "
                        "stationary: the risk never changes", choices=MODES)
    eval_every: int = setting(50, "iterations between evaluations", minimum=1)
    log_every: int = setting(10, "iterations between train records", minimum=1)
    histogram_bins: int = setting(24, "bins per axis of the trained-task histogram", minimum=1)


class LandscapesBenchmark(Benchmark):
    name = "landscapes-v0"
    presets = ("default",)
    config_class = LandscapesConfig

    def preset_values(self, method: str, preset: str) -> dict[str, Any]:
        return {"sampler": {}}

    def task_space(self, config: RunConfig) -> TaskSpace:
        return get_family(config.family).space  # type: ignore[attr-defined]

    def experiment(self, config: LandscapesConfig) -> LandscapesExperiment:  # type: ignore[override]
        return LandscapesExperiment(config)


class LandscapesExperiment:
    """One landscape run as a `pdts.experiments.Experiment`."""

    metric = Metric("true risk", higher_is_better=False, split="test")
    selection = None  # the final model is the result: no checkpoint is chosen on the test set

    def __init__(self, cfg: LandscapesConfig) -> None:
        self.cfg = cfg
        self.family = get_family(cfg.family)
        self.schedule = Schedule(cfg.iterations, cfg.eval_every, cfg.log_every)
        sampler = build_sampler(self.family, cfg.method, cfg.batch_size, cfg.seed, cfg.sampler)
        self.run = LandscapeRun(self.family, sampler, seed=cfg.seed, mode=cfg.mode)
        bins = cfg.histogram_bins
        unit_dim = self.family.space.to_unit(self.family.heldout[:1]).shape[1]
        self._plot_dims_exist = max(self.family.plot_dims) < unit_dim and unit_dim > 1
        self.hist = np.zeros((2, bins, bins))  # trained tasks on the plot axes: 1st / 2nd half
        self.window: list[float] = []  # the sampler's own batch pearson since the last record
        self._last = (0, 0.0)  # (updates, picked-ratio sum) at the last train record

    def counter(self) -> int:
        return self.run.updates

    def train(self, until: int) -> None:
        while self.run.updates < until:
            tasks, _, weights = self.run.step()
            pearson = self.run.sampler.stats.get("pearson")
            if pearson is not None and math.isfinite(pearson):
                self.window.append(float(pearson))
            self._histogram(tasks[weights > 0])

    def _histogram(self, trained: np.ndarray) -> None:
        if not self._plot_dims_exist or trained.shape[0] == 0:
            return
        bins = self.cfg.histogram_bins
        half = int(self.run.updates > self.cfg.iterations // 2)
        unit = self.family.space.to_unit(trained)[:, list(self.family.plot_dims)]
        idx = np.clip((unit * bins).astype(int), 0, bins - 1)
        np.add.at(self.hist[half], (idx[:, 0], idx[:, 1]), 1)

    def train_record(self) -> dict[str, Any]:
        record: dict[str, Any] = {"evaluations": self.run.sampler.num_evaluations}
        updates, picked = self.run.updates, self.run.sums["picked"]
        if updates > self._last[0]:
            record["picked_ratio"] = (picked - self._last[1]) / (updates - self._last[0])
        if self.window:
            record["pearson"] = float(np.mean(self.window))
        self.window, self._last = [], (updates, picked)
        return record

    def evaluate(self) -> Evaluation:
        extra: dict[str, Any] = {}
        if self.run.updates > 0:
            pcc = self.run.measure_pcc()
            metrics = self.run.metrics()
            extra = {k: metrics[k] for k in ("picked_ratio", "trained_ratio", "top10_hit",
                                             "evaluations")}
            if pcc is not None:
                extra["pcc_heldout"] = pcc
        return Evaluation({"test": self.run.learner.heldout_risk()}, extra)

    def finish(self) -> dict[str, Any]:
        metrics = self.run.metrics()
        extra = {"family": self.family.name, "initial": self.run.initial,
                 "eta": self.run.learner.eta, "mode": self.cfg.mode}
        extra.update({k: metrics[k] for k in ("picked_ratio", "trained_ratio", "top10_hit",
                                              "pcc_mean", "ms_per_iteration")})
        return {"evaluations": self.run.sampler.num_evaluations, "extra": extra}

    def metadata(self) -> dict[str, Any]:
        space = self.family.space
        i, j = self.family.plot_dims
        histogram = None
        if self._plot_dims_exist:
            if isinstance(space, Box):
                extent = [[float(space.low[d]), float(space.high[d])] for d in (i, j)]
            else:  # pools: the bins span the unit coordinates of the features
                extent = [[0.0, 1.0], [0.0, 1.0]]
            histogram = {"axes": [i, j], "bins": self.cfg.histogram_bins, "extent": extent,
                         "counts": self.hist.tolist()}
        return {
            "metric": dataclasses.asdict(self.metric), "budget_unit": "iteration",
            "task_space": space.to_config(), "axis_names": list(self.family.axis_names),
            "ood": None, "histogram": histogram,
        }

    def timers(self) -> dict[str, float]:
        return dict(self.run.seconds)

    def state_dict(self) -> dict[str, Any]:
        return {"run": self.run.state_dict(), "hist": self.hist.copy(),
                "window": list(self.window), "last": list(self._last)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.run.load_state_dict(state["run"])
        self.hist = np.array(state["hist"])
        self.window = list(state["window"])
        self._last = (int(state["last"][0]), float(state["last"][1]))

    def close(self) -> None:
        """Nothing to release."""
