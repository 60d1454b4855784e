"""The guarantees `TaskSampler` gives every sampler: nothing lost, nothing silent.

Bad input raises a `PDTSError` naming the argument and leaves the sampler as it was; an empty batch
is a no-op; a rejected state changes nothing.
"""

import copy
import re

import numpy as np
import pytest

import pdts
from pdts.samplers.base import MAX_ABS_RISK
from pdts.testing import check_sampler, corrupted_states, states_equal

BOX = pdts.Box([0.1, 0.0], [5.0, np.pi], names=["amplitude", "phase"])
FAST_MODEL = {"risk_learner": {"hidden": 4, "z_dim": 2, "z_samples": 2}}


def _make(name, space=BOX, seed=0, batch_size=4):
    info = pdts.samplers.method_info(name)
    settings = FAST_MODEL if info.trains_risk_model else {}
    return pdts.make_sampler(name, space, batch_size=batch_size, seed=seed, **settings)


def _risks(tasks):
    return np.sin(tasks).sum(axis=1)


def _run(sampler, iterations=2):
    for _ in range(iterations):
        tasks = sampler.sample()
        sampler.update(tasks, _risks(tasks))


@pytest.mark.parametrize("name", ["pdts", "mpts"])
def test_empty_batch_after_training_keeps_the_default_sampler_working(name):
    # the reported failure: one empty batch broke every later call of PDTS and MPTS
    sampler = pdts.make_sampler(name, BOX, batch_size=4, seed=0)
    sampler.update(sampler.sample(), np.ones(4))
    weights = sampler.update(np.zeros((0, 2)), np.zeros(0))
    assert weights.shape == (0,) and sampler.num_updates == 1
    tasks = sampler.sample()
    assert np.all(BOX.contains(tasks))
    sampler.update(tasks, np.ones(4))
    assert sampler.num_updates == 2


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_an_empty_batch_is_a_no_op(name):
    sampler, twin = _make(name), _make(name)
    _run(sampler)
    _run(twin)
    for empty_tasks, empty_risks in [(np.zeros((0, 2)), np.zeros(0)), ([], [])]:
        before = copy.deepcopy(sampler.state_dict())
        assert sampler.update(empty_tasks, empty_risks).shape == (0,)
        assert states_equal(sampler.state_dict(), before)
    assert np.array_equal(sampler.sample(), twin.sample())


@pytest.mark.parametrize("name", pdts.available_samplers())
@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan, MAX_ABS_RISK, -1e30])
def test_non_finite_and_absurd_risks_are_rejected_without_effect(name, bad):
    sampler = _make(name)
    _run(sampler, 1)
    tasks = sampler.sample()
    risks = _risks(tasks)
    risks[1] = bad
    before = copy.deepcopy(sampler.state_dict())
    with pytest.raises(pdts.InputDataError, match="`risks` must"):
        sampler.update(tasks, risks)
    assert states_equal(sampler.state_dict(), before)
    sampler.update(tasks, _risks(tasks))  # still usable
    assert sampler.num_updates == 2


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_large_but_admissible_risks_keep_the_sampler_usable(name):
    sampler = _make(name)
    tasks = sampler.sample()
    weights = sampler.update(tasks, np.full(tasks.shape[0], 0.5 * MAX_ABS_RISK))
    assert np.all(np.isfinite(weights))
    _run(sampler)
    assert sampler.num_updates == 3


def test_gdrm_weights_stay_finite_when_eta_times_risk_overflows():
    sampler = pdts.make_sampler("gdrm", BOX, batch_size=4, seed=0, eta=1e300)
    tasks = sampler.sample()
    weights = sampler.update(tasks, np.array([1e11, -1e11, 0.0, 1e11]))
    assert np.array_equal(weights, [2.0, 0.0, 0.0, 2.0])


def test_a_state_of_another_space_is_rejected():
    one_d = pdts.make_sampler("erm", pdts.Box([0.0], [1.0]), batch_size=4, seed=0)
    two_d = pdts.make_sampler("erm", pdts.Box([0.0, 0.0], [1.0, 1.0]), batch_size=4, seed=0)
    before = copy.deepcopy(two_d.state_dict())
    with pytest.raises(pdts.InputDataError, match=r"`state\['space'\]` must describe"):
        two_d.load_state_dict(one_d.state_dict())
    assert states_equal(two_d.state_dict(), before)


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_every_corrupted_state_is_rejected_and_changes_nothing(name):
    sampler = _make(name)
    _run(sampler)
    good = copy.deepcopy(sampler.state_dict())
    for label, bad in corrupted_states(good).items():
        with pytest.raises(pdts.PDTSError, match="`state"):
            sampler.load_state_dict(bad)
        assert states_equal(sampler.state_dict(), good), label
    sampler.load_state_dict(good)


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_another_samplers_state_is_rejected(name):
    other = "erm" if name != "erm" else "pdts"
    sampler = _make(name)
    expected = re.escape(f"`state['sampler']` must be {name!r}")
    with pytest.raises(pdts.InputDataError, match=expected):
        sampler.load_state_dict(_make(other).state_dict())


def test_counters_cannot_be_set_to_nonsense():
    sampler = _make("erm")
    with pytest.raises(pdts.InputDataError, match="`num_evaluations` must be an integer >= 0"):
        sampler.num_evaluations = -7
    with pytest.raises(pdts.InputDataError, match="`num_updates` must be an integer >= 0"):
        sampler.num_updates = 2.5
    state = sampler.state_dict()
    state["num_evaluations"] = -7
    with pytest.raises(pdts.InputDataError, match=r"`state\['num_evaluations'\]` must be"):
        sampler.load_state_dict(state)
    assert sampler.num_evaluations == 0


INDEXED = pdts.IndexedSpace(500)
INDEXED_WITH_FEATURES = pdts.IndexedSpace(
    500, features=np.random.default_rng(0).random((500, 3)))


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_samplers_run_on_an_indexed_space(name):
    sampler = _make(name, INDEXED, batch_size=8)
    for _ in range(3):
        tasks = sampler.sample()
        assert tasks.shape[1] == 1 and np.all(INDEXED.contains(tasks))
        if name in ("pdts", "mpts+p", "mpts+d"):  # pools of 64 B = 512 > 500 distinct ids
            assert len(np.unique(tasks)) == tasks.shape[0]
        sampler.update(tasks.astype(np.int64), tasks[:, 0] / 500.0)  # int ids are accepted
    state = sampler.state_dict()
    assert state["space"]["fingerprint"] == INDEXED.fingerprint


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_samplers_run_on_an_indexed_space_with_features(name):
    sampler = _make(name, INDEXED_WITH_FEATURES, batch_size=8)
    for _ in range(2):
        tasks = sampler.sample()
        assert np.all(INDEXED_WITH_FEATURES.contains(tasks))
        sampler.update(tasks, INDEXED_WITH_FEATURES.features(tasks).sum(axis=1))


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_every_sampler_conforms_on_an_indexed_space(name):
    check_sampler(lambda seed: _make(name, INDEXED, seed=seed, batch_size=8))


def test_parse_variant_reads_label_method_and_json_settings():
    from pdts.samplers import parse_variant

    assert parse_variant('g2=pdts:{"gamma": 2}') == ("g2", "pdts", {"gamma": 2})
    assert parse_variant("plain=erm") == ("plain", "erm", {})
    for bad, message in (("pdts", "LABEL=METHOD"), ("=pdts", "LABEL=METHOD"),
                         ("x=", "LABEL=METHOD"), ("x=pdts:[1]", "JSON object"),
                         ("x=pdts:{bad", "JSON object")):
        with pytest.raises(pdts.InputDataError, match=message):
            parse_variant(bad)
