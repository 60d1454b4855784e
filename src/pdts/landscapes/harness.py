"""Run one sampler on one landscape and measure what it did.

Per iteration, through the public sampler API only:

    tasks = sampler.sample()                          # timed
    true = learner.risk(tasks)                        # noise-free, before training on them
    weights = sampler.update(tasks, noise(true))      # timed
    learner.train(tasks, weights)                     # "learning" mode; nothing if "stationary"

Measured (all on the TRUE risk):

- `cvar0.9`, `cvar0.5`, `mean` of the final risk over the family's fixed held-out set;
- `picked_ratio`: mean risk of the evaluated batch / mean held-out risk at the same moment (the
  expected mean of a uniform batch), averaged over iterations; > 1 means harder than uniform;
- `trained_ratio`: the same with each task weighted by its training weight (DRM evaluates a
  uniform 2B batch, so its picks look uniform; what it trains on does not);
- `top10_hit`: fraction of evaluated tasks inside the current top decile of the held-out risk;
- `pcc`: Pearson correlation of `sampler.predict(heldout)` (posterior mean) with the current true
  held-out risk, for samplers that have `predict`; `pcc_mean` averages it over the run;
- `ms_per_iteration`: wall time of `sample()` + `update()` only; `evaluations`: tasks evaluated.

Measuring `predict` must not change the run, so the sampler's state is saved and restored around
it (`state_dict` / `load_state_dict`). Runs are deterministic given the seed: the sampler is
seeded with it, the observation noise with `[seed, NOISE_STREAM]`. Samplers do not know their
budget, so the metrics at `checkpoints` equal those of separate shorter runs with the same seed.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Sequence

import numpy as np

from pdts.errors import InputDataError, check_positive_int
from pdts.landscapes.families import Family, get_family
from pdts.landscapes.learner import SimulatedLearner
from pdts.metrics import cvar, pearson
from pdts.samplers import TaskSampler, make_sampler
from pdts.spaces import TaskSpace

NOISE_STREAM = 0x1A5D
MODES = ("learning", "stationary")
SamplerFactory = Callable[[TaskSpace, int, int], TaskSampler]


def risk_summary(risk: np.ndarray) -> dict[str, float]:
    """CVaR_0.9, CVaR_0.5 and mean of per-task true risks."""
    return {"cvar0.9": cvar(risk, 0.9), "cvar0.5": cvar(risk, 0.5), "mean": float(risk.mean())}


class LandscapeRun:
    """One sampler on one family: the iteration of the module docstring and its running sums.

    `run_landscape` drives it to a budget; the `landscapes-v0` benchmark drives it through the
    shared experiment runner (hence `state_dict`).
    """

    def __init__(self, family: Family, sampler: TaskSampler, *, seed: int,
                 mode: str = "learning", eta: float | None = None) -> None:
        if mode not in MODES:
            raise InputDataError(f"`mode` must be one of {list(MODES)}; got {mode!r}")
        self.family, self.sampler = family, sampler
        self.learner = SimulatedLearner(family, eta=eta, stationary=(mode == "stationary"))
        self.noise_rng = np.random.default_rng([seed, NOISE_STREAM])
        self.can_predict = callable(getattr(sampler, "predict", None))
        self.initial = risk_summary(self.learner.heldout_risk())
        self.updates = 0
        self.sums = {"picked": 0.0, "trained": 0.0, "top10": 0.0}
        self.pccs: list[float] = []
        self.pcc_at = -1
        self.seconds = {"sampler": 0.0, "learner": 0.0}

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One iteration; returns the evaluated tasks, their true risks and their weights."""
        t0 = time.perf_counter()
        heldout_risk = self.learner.heldout_risk()
        t1 = time.perf_counter()
        tasks = self.sampler.sample()
        t2 = time.perf_counter()
        true = self.learner.risk(tasks)
        observed = self.family.noise(true, self.noise_rng)
        t3 = time.perf_counter()
        weights = np.asarray(self.sampler.update(tasks, observed), dtype=np.float64)
        t4 = time.perf_counter()
        reference = float(heldout_risk.mean())
        self.sums["picked"] += float(true.mean()) / reference
        total_weight = float(weights.sum())
        trained = float(weights @ true) / total_weight if total_weight > 0 else float(true.mean())
        self.sums["trained"] += trained / reference
        self.sums["top10"] += float(np.mean(true >= np.quantile(heldout_risk, 0.9)))
        self.learner.train(tasks, weights)
        self.updates += 1
        self.seconds["sampler"] += (t2 - t1) + (t4 - t3)
        self.seconds["learner"] += (t1 - t0) + (t3 - t2) + (time.perf_counter() - t4)
        return tasks, true, weights

    def measure_pcc(self) -> float | None:
        """Pearson correlation of the risk model's posterior mean with the current true risk on
        the held-out tasks (None without `predict` or if either side is constant)."""
        if not self.can_predict:
            return None
        state = self.sampler.state_dict()
        try:
            mean, _ = self.sampler.predict(self.family.heldout)  # type: ignore[attr-defined]
        finally:
            self.sampler.load_state_dict(state)
        value = pearson(np.asarray(mean, dtype=np.float64).ravel(), self.learner.heldout_risk())
        if math.isnan(value):
            return None
        self.pccs.append(value)
        self.pcc_at = self.updates
        return value

    def metrics(self) -> dict[str, Any]:
        """The metrics of the module docstring at the current update count."""
        n = max(self.updates, 1)
        record: dict[str, Any] = dict(risk_summary(self.learner.heldout_risk()))
        record.update(
            updates=self.updates,
            evaluations=int(self.sampler.num_evaluations),
            picked_ratio=self.sums["picked"] / n,
            trained_ratio=self.sums["trained"] / n,
            top10_hit=self.sums["top10"] / n,
            pcc=self.pccs[-1] if self.pccs and self.pcc_at == self.updates else None,
            pcc_mean=float(np.mean(self.pccs)) if self.pccs else None,
            ms_per_iteration=1000.0 * self.seconds["sampler"] / n,
        )
        return record

    def state_dict(self) -> dict[str, Any]:
        return {"sampler": self.sampler.state_dict(), "learner": self.learner.state_dict(),
                "noise_rng": self.noise_rng.bit_generator.state, "updates": self.updates,
                "sums": dict(self.sums), "pccs": list(self.pccs), "pcc_at": self.pcc_at,
                "seconds": dict(self.seconds)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.sampler.load_state_dict(state["sampler"])
        self.learner.load_state_dict(state["learner"])
        self.noise_rng.bit_generator.state = state["noise_rng"]
        self.updates = int(state["updates"])
        self.sums, self.pccs = dict(state["sums"]), list(state["pccs"])
        self.pcc_at, self.seconds = int(state["pcc_at"]), dict(state["seconds"])


def build_sampler(family: Family, method: str | SamplerFactory, batch_size: int, seed: int,
                  settings: dict[str, Any] | None = None) -> TaskSampler:
    """`pdts.make_sampler(method, family.space, ...)`, or `method(space, batch_size, seed)`."""
    if isinstance(method, str):
        return make_sampler(method, family.space, batch_size=batch_size, seed=seed,
                            **(settings or {}))
    return method(family.space, batch_size, seed)


def run_landscape(
    family: str | Family,
    method: str | SamplerFactory,
    *,
    budget: int,
    batch_size: int,
    seed: int,
    settings: dict[str, Any] | None = None,
    mode: str = "learning",
    checkpoints: Sequence[int] = (),
    pcc_every: int = 25,
    record_picks: bool = False,
    eta: float | None = None,
) -> dict[str, Any]:
    """Run `method` for `budget` updates on `family` and return the metrics (module docstring).

    Args:
        family: a name from `available_families()` or a `Family`.
        method: a sampler name for `pdts.make_sampler`, or a factory
            `(space, batch_size, seed) -> TaskSampler` (used by the tests' oracle).
        budget: number of `update` calls.
        batch_size: `B`.
        seed: seeds the sampler and the observation noise.
        settings: keyword settings for `make_sampler`.
        mode: "learning" (the simulated learner trains on the batches) or "stationary".
        checkpoints: update counts < budget at which the same metrics are also recorded.
        pcc_every: measure the risk model's held-out PCC every this many updates (and at every
            checkpoint and the end).
        record_picks: also return every evaluated task and its weight (for plots).
        eta: learner strength; None = the family's calibrated value.

    Returns:
        A JSON-ready dict: the run's identity, `initial` (the held-out risk before training),
        `final` metrics, and `checkpoints` {str(updates): metrics}; plus `picks`/`pick_weights`
        (arrays, not JSON) if `record_picks`.
    """
    fam = get_family(family)
    budget = check_positive_int(budget, "budget")
    batch_size = check_positive_int(batch_size, "batch_size")
    seed = check_positive_int(seed, "seed", minimum=0)
    pcc_every = check_positive_int(pcc_every, "pcc_every")
    if mode not in MODES:
        raise InputDataError(f"`mode` must be one of {list(MODES)}; got {mode!r}")
    marks = sorted({check_positive_int(c, "checkpoints") for c in checkpoints})
    if marks and marks[-1] >= budget:
        raise InputDataError(f"`checkpoints` must all be < budget ({budget}); got {marks[-1]}")
    sampler = build_sampler(fam, method, batch_size, seed, settings)
    run = LandscapeRun(fam, sampler, seed=seed, mode=mode, eta=eta)
    picks: list[np.ndarray] = []
    pick_weights: list[np.ndarray] = []
    snapshots: dict[str, dict[str, Any]] = {}
    for step in range(1, budget + 1):
        tasks, _, weights = run.step()
        if record_picks:
            picks.append(tasks)
            pick_weights.append(weights)
        is_mark = step in marks or step == budget
        if step % pcc_every == 0 or is_mark:
            run.measure_pcc()
        if is_mark:
            snapshots[str(step)] = run.metrics()

    result: dict[str, Any] = {
        "family": fam.name,
        "method": method if isinstance(method, str) else getattr(sampler, "name", "custom"),
        "settings": settings or {},
        "mode": mode,
        "budget": budget,
        "batch_size": batch_size,
        "seed": seed,
        "eta": run.learner.eta,
        "initial": run.initial,
        "final": snapshots.pop(str(budget)),
        "checkpoints": snapshots,
    }
    if record_picks:
        result["picks"] = np.concatenate(picks)
        result["pick_weights"] = np.concatenate(pick_weights)
    return result
