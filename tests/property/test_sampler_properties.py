"""Property: whatever a user feeds a sampler, it answers with a `PDTSError` naming the argument or
accepts the input, and it is never left unusable.

Every registered sampler on every space type, with random shapes and dtypes, NaN/inf, empty
batches, rows outside the space, and random corruptions of state dicts.
"""

import copy

import numpy as np
import pytest

pytest.importorskip("hypothesis")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

import pdts  # noqa: E402
from pdts.testing import states_equal  # noqa: E402

FAST = settings(deadline=None, max_examples=8, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

SPACES = {
    "box": pdts.Box([0.1, 0.0], [5.0, np.pi], names=["amplitude", "phase"]),
    "finite": pdts.FiniteSpace(np.random.default_rng(0).random((30, 2))),
    "indexed": pdts.IndexedSpace(200),
    "indexed_features": pdts.IndexedSpace(
        200, features=np.random.default_rng(1).random((200, 3))),
}
SAMPLERS = pdts.available_samplers()


def _trains(name):
    return pdts.samplers.method_info(name).trains_risk_model


def _spaces_for(name):
    return list(SPACES)


_TRAINED: dict = {}


def _make(name, space_key):
    """A sampler after one update (the reported failures needed a trained sampler), restored
    from a cached state so that every example starts from the same point."""
    if (name, space_key) not in _TRAINED:
        space = SPACES[space_key]
        settings_ = {"risk_learner": {"hidden": 4, "z_dim": 2, "z_samples": 2}} if _trains(
            name) else {}
        sampler = pdts.make_sampler(name, space, batch_size=4, seed=0, **settings_)
        tasks = sampler.sample()
        sampler.update(tasks, _risks(space, tasks))
        _TRAINED[name, space_key] = sampler, copy.deepcopy(sampler.state_dict())
    sampler, state = _TRAINED[name, space_key]
    sampler.load_state_dict(copy.deepcopy(state))
    return sampler


def _risks(space, tasks):
    return np.sin(3.0 * space.to_unit(tasks)).sum(axis=1)


def _still_usable(sampler):
    tasks = sampler.sample()
    assert np.all(sampler.space.contains(tasks))
    weights = sampler.update(tasks, _risks(sampler.space, tasks))
    assert weights.shape == (tasks.shape[0],) and np.all(np.isfinite(weights))


def _mentions(error, *arguments):
    return any(f"`{a}" in str(error) for a in arguments)


DTYPES = st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.int8, np.uint8,
                          np.bool_, np.complex128])


@st.composite
def arrays(draw, max_dims=3):
    """Random arrays, lists and odd objects, with NaN/inf and empty shapes."""
    kind = draw(st.sampled_from(["array", "array", "array", "list", "object"]))
    if kind == "object":
        return draw(st.sampled_from([None, "tasks", {"a": 1}, object(), [[1.0], [1.0, 2.0]],
                                     [None, 1.0], 3.0]))
    dtype = draw(DTYPES)
    shape = draw(hnp.array_shapes(min_dims=0, max_dims=max_dims, min_side=0, max_side=5))
    elements = None
    if np.dtype(dtype).kind == "f":
        finite = st.floats(-1e40 if dtype is np.float64 else -10.0,
                           1e40 if dtype is np.float64 else 10.0,
                           width=np.dtype(dtype).itemsize * 8)
        elements = st.one_of(finite, st.sampled_from([np.nan, np.inf, -np.inf]))
    value = draw(hnp.arrays(dtype, shape, elements=elements))
    return value.tolist() if kind == "list" else value


@st.composite
def near_valid_batches(draw, space, n_max=6):
    """Mostly valid tasks with a few targeted defects: outside rows, NaN, wrong counts."""
    n = draw(st.integers(0, n_max))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    tasks = space.sample(max(n, 1), rng)[:n]
    risks = rng.normal(size=n) * 10 ** draw(st.integers(-3, 13))
    defect = draw(st.sampled_from(["none", "outside", "nan_task", "nan_risk", "count", "inf",
                                   "transpose", "fraction"]))
    if n and defect == "outside":
        tasks[draw(st.integers(0, n - 1))] += 1e3
    elif n and defect == "nan_task":
        tasks[draw(st.integers(0, n - 1)), 0] = np.nan
    elif n and defect == "nan_risk":
        risks[draw(st.integers(0, n - 1))] = np.nan
    elif n and defect == "inf":
        risks[draw(st.integers(0, n - 1))] = -np.inf
    elif defect == "count":
        risks = np.append(risks, 1.0)
    elif defect == "transpose" and n > 1:
        tasks = tasks.T
    elif n and defect == "fraction":
        tasks[0, 0] += 0.5  # inside a Box, not a task of a finite or indexed space
    return tasks, risks


def _must_reject(space, tasks, risks):
    """Whether `update(tasks, risks)` must fail (a necessary, not sufficient, condition)."""
    tasks, risks = np.asarray(tasks, dtype=float), np.asarray(risks, dtype=float)
    if not (np.all(np.isfinite(tasks)) and np.all(np.isfinite(risks))):
        return True
    if risks.ndim != 1 or tasks.ndim != 2 or tasks.shape != (risks.shape[0], space.dim):
        return tasks.size != 0 or risks.size != 0
    return bool(np.any(np.abs(risks) >= pdts.samplers.base.MAX_ABS_RISK)
                or not np.all(space.contains(tasks)))


@pytest.mark.parametrize("name", SAMPLERS)
@FAST
@given(data=st.data())
def test_update_rejects_bad_batches_cleanly(name, data):
    space_key = data.draw(st.sampled_from(_spaces_for(name)))
    space = SPACES[space_key]
    sampler = _make(name, space_key)
    tasks, risks = data.draw(near_valid_batches(space))
    before = copy.deepcopy(sampler.state_dict())
    try:
        weights = sampler.update(tasks, risks)
    except pdts.PDTSError as error:
        assert _mentions(error, "tasks", "risks"), error
        assert states_equal(sampler.state_dict(), before), "a rejected update changed state"
    else:
        assert not _must_reject(space, tasks, risks), "a bad batch was accepted"
        assert weights.shape == (len(tasks),) and np.all(np.isfinite(weights))
        if len(tasks) == 0:
            assert states_equal(sampler.state_dict(), before), "an empty batch changed state"
    _still_usable(sampler)


@pytest.mark.parametrize("name", SAMPLERS)
@FAST
@given(data=st.data(), tasks=arrays(), risks=arrays(max_dims=2))
def test_update_with_arbitrary_objects_never_raises_anything_else(name, data, tasks, risks):
    sampler = _make(name, data.draw(st.sampled_from(_spaces_for(name))))
    before = copy.deepcopy(sampler.state_dict())
    try:
        sampler.update(tasks, risks)
    except pdts.PDTSError as error:
        assert _mentions(error, "tasks", "risks"), error
        assert states_equal(sampler.state_dict(), before)
    _still_usable(sampler)


# ---- state dicts ------------------------------------------------------------------------------

JUNK = st.one_of(st.none(), st.integers(-10, 10), st.floats(allow_nan=True), st.text(max_size=5),
                 st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=3),
                                                                       st.integers(), max_size=2),
                 st.builds(np.zeros, st.integers(0, 3)))


def _different_type(original, junk):
    return type(junk) is not type(original) and not (
        isinstance(original, int) and isinstance(junk, int))


BASE_KEYS = ("sampler", "space", "batch_size", "rng", "num_evaluations", "num_updates", "stats")


@st.composite
def corruptions(draw, state, keys):
    """A copy of `state` with some of `keys` dropped or given a value of another type."""
    bad = copy.deepcopy(state)
    chosen = draw(st.lists(st.sampled_from(keys), min_size=1, max_size=3, unique=True))
    for key in chosen:
        if draw(st.booleans()):
            del bad[key]
        else:
            junk = draw(JUNK.filter(lambda j, k=key: _different_type(state[k], j)))
            bad[key] = junk
    return bad


@pytest.mark.parametrize("name", SAMPLERS)
@FAST
@given(data=st.data())
def test_corrupted_states_are_rejected_and_change_nothing(name, data):
    sampler = _make(name, data.draw(st.sampled_from(_spaces_for(name))))
    good = copy.deepcopy(sampler.state_dict())
    bad = data.draw(corruptions(good, BASE_KEYS))
    with pytest.raises(pdts.PDTSError, match="`state"):
        sampler.load_state_dict(bad)
    assert states_equal(sampler.state_dict(), good)
    _still_usable(sampler)


def _model_keys(name):
    keys = set(_make(name, "box").state_dict()) - set(BASE_KEYS)
    return tuple(sorted(keys))


MODEL_SAMPLERS = [n for n in SAMPLERS if _trains(n)]


@pytest.mark.parametrize("name", MODEL_SAMPLERS)
@FAST
@given(data=st.data())
def test_corrupted_model_state_is_rejected_and_changes_nothing(name, data):
    sampler = _make(name, "box")
    good = copy.deepcopy(sampler.state_dict())
    bad = data.draw(corruptions(good, _model_keys(name)))
    with pytest.raises(pdts.PDTSError, match="`state"):
        sampler.load_state_dict(bad)
    assert states_equal(sampler.state_dict(), good)
    _still_usable(sampler)


@pytest.mark.parametrize("name", SAMPLERS)
@FAST
@given(data=st.data(), other_name=st.sampled_from(SAMPLERS), batch_size=st.sampled_from([3, 4]))
def test_another_samplers_state_is_rejected(name, data, other_name, batch_size):
    space_key = data.draw(st.sampled_from(_spaces_for(name)))
    other_space = data.draw(st.sampled_from(_spaces_for(other_name)))
    if (other_name, other_space, batch_size) == (name, space_key, 4):
        return  # the same configuration: its state is legitimately accepted
    sampler = _make(name, space_key)
    good = copy.deepcopy(sampler.state_dict())
    other = pdts.make_sampler(other_name, SPACES[other_space], batch_size=batch_size, seed=1)
    with pytest.raises(pdts.PDTSError, match="`state"):
        sampler.load_state_dict(other.state_dict())
    assert states_equal(sampler.state_dict(), good)
    _still_usable(sampler)
