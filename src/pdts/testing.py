"""Tools for testing samplers and selectors: a conformance check and a loop-based reference.

`check_sampler` is the contract every sampler must meet (like scikit-learn's `check_estimator`);
third-party samplers can run it in their own test suites.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from typing import Any, Callable

import numpy as np
import torch

from pdts.errors import PDTSError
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


def _synthetic_risk(tasks: np.ndarray, space, bounds=None) -> np.ndarray:
    unit = space.to_unit(tasks)
    risk = np.sin(3.0 * unit).sum(axis=1) + unit[:, 0] ** 2
    if bounds is None:
        return risk
    # a sampler that declares `risk_bounds` (success rates: failure rates in [0, 1]) gets the
    # same surface squashed strictly inside its interval
    low, high = bounds
    return low + (high - low) / (1.0 + np.exp(-(risk - 1.0)))


def states_equal(a: Any, b: Any) -> bool:
    """Deep equality of two `state_dict()`s: dicts, sequences, NumPy arrays, torch tensors and
    numbers (NaN equals NaN, so a NaN statistic does not make a state differ from itself)."""
    if isinstance(a, Mapping) or isinstance(b, Mapping):
        return (isinstance(a, Mapping) and isinstance(b, Mapping) and a.keys() == b.keys()
                and all(states_equal(a[k], b[k]) for k in a))
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        return (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor)
                and a.dtype == b.dtype and a.shape == b.shape
                and bool(torch.equal(a, b) or torch.equal(a.isnan(), b.isnan())
                         and torch.equal(a.nan_to_num(), b.nan_to_num())))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a_arr, b_arr = np.asarray(a), np.asarray(b)
        return a_arr.shape == b_arr.shape and bool(np.array_equal(a_arr, b_arr, equal_nan=(
            a_arr.dtype.kind in "fc" and b_arr.dtype.kind in "fc")))
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return (isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b)
                and all(states_equal(x, y) for x, y in zip(a, b)))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def corrupted_states(state: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Named ways to break a `state_dict()` that `load_state_dict` must reject (each a copy)."""
    variants: dict[str, dict[str, Any]] = {}
    for key in state:
        variants[f"without {key!r}"] = {k: v for k, v in state.items() if k != key}
    wrong = {
        "sampler": "no-such-sampler",
        "batch_size": state["batch_size"] + 1,
        "num_evaluations": -7,
        "num_updates": 1.5,
        "rng": {"bit_generator": "PCG64", "state": "not a state"},
        "stats": ["not", "a", "dict"],
        "space": {"type": "box", "low": [0.0], "high": [1.0], "names": ["other"]},
    }
    for key, value in wrong.items():
        variants[f"{key}={value!r}"] = {**copy.deepcopy(state), key: value}
    variants["not a dict"] = list(state.items())  # type: ignore[assignment]
    return variants


def check_sampler(factory: Callable[[int], TaskSampler], iterations: int = 4) -> None:
    """Raise AssertionError if the sampler built by `factory(seed)` breaks the contract.

    A sampler with a `risk_bounds` attribute (`(low, high)`, e.g. the success-rate samplers'
    failure rates in `[0, 1]`) is fed risks inside that interval.

    Checks: shapes and dtype of `sample()`, tasks inside the space, weights shape and sign,
    evaluation and update counters, that `describe()` is plain JSON, same seed -> same tasks, that a sampler restored from
    `state_dict()` proposes exactly what the original proposes next, that an empty batch is a
    no-op, and that a rejected `update` or `load_state_dict` leaves the sampler unchanged.
    """
    sampler = factory(0)
    space = sampler.space
    bounds = getattr(sampler, "risk_bounds", None)
    described = sampler.describe()
    assert json.loads(json.dumps(described)) == described, "describe() must be plain JSON"
    assert described["batch_size"] == sampler.batch_size, described
    expected_evals = 0
    for it in range(iterations):
        tasks = sampler.sample()
        assert isinstance(tasks, np.ndarray) and tasks.dtype == np.float64, type(tasks)
        assert tasks.shape == (sampler.evaluations_per_sample, space.dim), tasks.shape
        assert np.all(space.contains(tasks)), "sample() returned tasks outside the space"
        expected_evals += tasks.shape[0]
        assert sampler.num_evaluations == expected_evals, sampler.num_evaluations
        weights = sampler.update(tasks, _synthetic_risk(tasks, space, bounds))
        assert isinstance(weights, np.ndarray) and weights.shape == (tasks.shape[0],)
        assert np.all(np.isfinite(weights)) and np.all(weights >= 0), weights
        assert weights.sum() > 0, "all-zero weights would train on nothing"
        assert sampler.num_updates == it + 1
    # a partial batch (e.g. some episodes unfinished) is accepted
    partial = sampler.sample()[:2]
    assert sampler.update(partial, _synthetic_risk(partial, space, bounds)).shape == (2,)

    first, second = factory(0), factory(0)
    for _ in range(iterations):
        a, b = first.sample(), second.sample()
        assert np.array_equal(a, b), "same seed gave different tasks"
        first.update(a, _synthetic_risk(a, space, bounds))
        second.update(b, _synthetic_risk(b, space, bounds))

    other = factory(1)
    assert not np.array_equal(other.sample(), factory(0).sample()), "seed has no effect"

    state = copy.deepcopy(first.state_dict())
    restored = factory(123)
    restored.load_state_dict(state)
    for _ in range(2):
        a, b = first.sample(), restored.sample()
        assert np.array_equal(a, b), "restored sampler diverged from the original"
        ra = _synthetic_risk(a, space, bounds)
        assert np.array_equal(first.update(a, ra), restored.update(b, ra))
    assert restored.num_evaluations == first.num_evaluations
    assert restored.num_updates == first.num_updates

    # `first` and `second` are twins from here on: whatever `first` rejects or ignores must not
    # make it diverge from `second`
    second.load_state_dict(copy.deepcopy(first.state_dict()))
    before = copy.deepcopy(first.state_dict())
    empty = first.update(np.zeros((0, space.dim)), np.zeros(0))
    assert isinstance(empty, np.ndarray) and empty.shape == (0,), "empty batch: empty weights"
    assert states_equal(first.state_dict(), before), "an empty batch changed the sampler"
    tasks = first.sample()
    bad_risks = _synthetic_risk(tasks, space, bounds)
    bad_risks[0] = np.nan
    try:
        first.update(tasks, bad_risks)
    except PDTSError:
        pass
    else:
        raise AssertionError("update() accepted a NaN risk")
    for label, bad in corrupted_states(copy.deepcopy(first.state_dict())).items():
        snapshot = copy.deepcopy(first.state_dict())
        try:
            first.load_state_dict(bad)
        except PDTSError:
            pass
        else:
            raise AssertionError(f"load_state_dict accepted a state {label}")
        assert states_equal(first.state_dict(), snapshot), (
            f"a rejected state {label} changed the sampler")
    twin_tasks = second.sample()
    assert np.array_equal(tasks, twin_tasks), "a rejected call changed what the sampler proposes"
    risks = _synthetic_risk(tasks, space, bounds)
    assert np.array_equal(first.update(tasks, risks), second.update(twin_tasks, risks))
    assert np.array_equal(first.sample(), second.sample()), (
        "a rejected call changed what the sampler learned")
