"""Tools for testing samplers and selectors: a conformance check and a loop-based reference.

`check_sampler` is the contract every sampler must meet (like scikit-learn's `check_estimator`);
third-party samplers can run it in their own test suites.
"""

from __future__ import annotations

import copy
from typing import Callable

import numpy as np

from pdts.samplers.base import TaskSampler


def reference_select_diverse(points, scores, k, gamma, *, objective="sum", score_scale=0.5,
                             pair_normalise=True) -> np.ndarray:
    """The straightforward double loop over candidates and the chosen set (the formula of
    `pdts.select_diverse`, written the way the authors' code computes it). For tests and the
    speed benchmark only: O(k^2 n d) Python-level work."""
    points = np.asarray(points, dtype=np.float64).reshape(len(scores), -1)
    scores = np.asarray(scores, dtype=np.float64)
    n = len(scores)
    weight = gamma / (k * (k - 1)) if objective != "min" and pair_normalise and k > 1 else gamma
    chosen: list[int] = []
    for _ in range(k):
        best, best_value = -1, -np.inf
        for u in range(n):
            if u in chosen:
                continue
            value = score_scale * scores[u]
            if chosen:
                dists = [float(np.linalg.norm(points[u] - points[j])) for j in chosen]
                if objective == "sum":
                    value += weight * sum(dists)
                elif objective == "sum_squared":
                    value += weight * sum(d * d for d in dists)
                else:
                    value += weight * min(dists)
            if value > best_value:
                best, best_value = u, value
        chosen.append(best)
    return np.asarray(chosen, dtype=np.int64)


def _synthetic_risk(tasks: np.ndarray, space) -> np.ndarray:
    unit = space.to_unit(tasks)
    return np.sin(3.0 * unit).sum(axis=1) + unit[:, 0] ** 2


def check_sampler(factory: Callable[[int], TaskSampler], iterations: int = 4) -> None:
    """Raise AssertionError if the sampler built by `factory(seed)` breaks the contract.

    Checks: shapes and dtype of `sample()`, tasks inside the space, weights shape and sign,
    evaluation and update counters, same seed -> same tasks, and that a sampler restored from
    `state_dict()` proposes exactly what the original proposes next.
    """
    sampler = factory(0)
    space = sampler.space
    expected_evals = 0
    for it in range(iterations):
        tasks = sampler.sample()
        assert isinstance(tasks, np.ndarray) and tasks.dtype == np.float64, type(tasks)
        assert tasks.shape == (sampler.evaluations_per_sample, space.dim), tasks.shape
        assert np.all(space.contains(tasks)), "sample() returned tasks outside the space"
        expected_evals += tasks.shape[0]
        assert sampler.num_evaluations == expected_evals, sampler.num_evaluations
        weights = sampler.update(tasks, _synthetic_risk(tasks, space))
        assert isinstance(weights, np.ndarray) and weights.shape == (tasks.shape[0],)
        assert np.all(np.isfinite(weights)) and np.all(weights >= 0), weights
        assert weights.sum() > 0, "all-zero weights would train on nothing"
        assert sampler.num_updates == it + 1
    # a partial batch (e.g. some episodes unfinished) is accepted
    partial = sampler.sample()[:2]
    assert sampler.update(partial, _synthetic_risk(partial, space)).shape == (2,)

    first, second = factory(0), factory(0)
    for _ in range(iterations):
        a, b = first.sample(), second.sample()
        assert np.array_equal(a, b), "same seed gave different tasks"
        first.update(a, _synthetic_risk(a, space))
        second.update(b, _synthetic_risk(b, space))

    other = factory(1)
    assert not np.array_equal(other.sample(), factory(0).sample()), "seed has no effect"

    state = copy.deepcopy(first.state_dict())
    restored = factory(123)
    restored.load_state_dict(state)
    for _ in range(2):
        a, b = first.sample(), restored.sample()
        assert np.array_equal(a, b), "restored sampler diverged from the original"
        ra = _synthetic_risk(a, space)
        assert np.array_equal(first.update(a, ra), restored.update(b, ra))
    assert restored.num_evaluations == first.num_evaluations
    assert restored.num_updates == first.num_updates
