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


def _risk_summary(risk: np.ndarray) -> dict[str, float]:
    return {"cvar0.9": cvar(risk, 0.9), "cvar0.5": cvar(risk, 0.5), "mean": float(risk.mean())}


def _predict_pcc(sampler: TaskSampler, heldout: np.ndarray, true_risk: np.ndarray) -> float | None:
    state = sampler.state_dict()
    try:
        mean, _ = sampler.predict(heldout)  # type: ignore[attr-defined]
    finally:
        sampler.load_state_dict(state)
    value = pearson(np.asarray(mean, dtype=np.float64).ravel(), true_risk)
    return None if math.isnan(value) else value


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
    if isinstance(method, str):
        sampler = make_sampler(method, fam.space, batch_size=batch_size, seed=seed,
                               **(settings or {}))
        method_name = method
    else:
        sampler = method(fam.space, batch_size, seed)
        method_name = getattr(sampler, "name", type(sampler).__name__)
    learner = SimulatedLearner(fam, eta=eta, stationary=(mode == "stationary"))
    noise_rng = np.random.default_rng([seed, NOISE_STREAM])
    can_predict = callable(getattr(sampler, "predict", None))

    sums = {"picked": 0.0, "trained": 0.0, "top10": 0.0}
    pccs: list[float] = []
    sampler_seconds = 0.0
    picks: list[np.ndarray] = []
    pick_weights: list[np.ndarray] = []
    snapshots: dict[str, dict[str, Any]] = {}
    initial = _risk_summary(learner.heldout_risk())

    def snapshot(updates: int, heldout_risk: np.ndarray) -> dict[str, Any]:
        record: dict[str, Any] = dict(_risk_summary(heldout_risk))
        record.update(
            updates=updates,
            evaluations=int(sampler.num_evaluations),
            picked_ratio=sums["picked"] / updates,
            trained_ratio=sums["trained"] / updates,
            top10_hit=sums["top10"] / updates,
            pcc=pccs[-1] if can_predict and pccs and pcc_at == updates else None,
            pcc_mean=float(np.mean(pccs)) if pccs else None,
            ms_per_iteration=1000.0 * sampler_seconds / updates,
        )
        return record

    pcc_at = -1
    for step in range(1, budget + 1):
        heldout_risk = learner.heldout_risk()
        start = time.perf_counter()
        tasks = sampler.sample()
        sampler_seconds += time.perf_counter() - start
        true = learner.risk(tasks)
        observed = fam.noise(true, noise_rng)
        start = time.perf_counter()
        weights = np.asarray(sampler.update(tasks, observed), dtype=np.float64)
        sampler_seconds += time.perf_counter() - start

        reference = float(heldout_risk.mean())
        sums["picked"] += float(true.mean()) / reference
        total_weight = float(weights.sum())
        trained = float(weights @ true) / total_weight if total_weight > 0 else float(true.mean())
        sums["trained"] += trained / reference
        threshold = float(np.quantile(heldout_risk, 0.9))
        sums["top10"] += float(np.mean(true >= threshold))
        if record_picks:
            picks.append(tasks)
            pick_weights.append(weights)

        learner.train(tasks, weights)
        is_mark = step in marks or step == budget
        if can_predict and (step % pcc_every == 0 or is_mark):
            value = _predict_pcc(sampler, fam.heldout, learner.heldout_risk())
            if value is not None:
                pccs.append(value)
                pcc_at = step
        if is_mark:
            snapshots[str(step)] = snapshot(step, learner.heldout_risk())

    final = snapshots.pop(str(budget))
    result: dict[str, Any] = {
        "family": fam.name,
        "method": method_name,
        "settings": settings or {},
        "mode": mode,
        "budget": budget,
        "batch_size": batch_size,
        "seed": seed,
        "eta": learner.eta,
        "initial": initial,
        "final": final,
        "checkpoints": snapshots,
    }
    if record_picks:
        result["picks"] = np.concatenate(picks)
        result["pick_weights"] = np.concatenate(pick_weights)
    return result
