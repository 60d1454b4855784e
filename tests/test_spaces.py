import json

import numpy as np
import pytest
import torch

import pdts
from pdts.spaces import space_from_config


def test_box_sampling_units_and_round_trip():
    space = pdts.Box([0.1, 0.0], [5.0, np.pi], names=["amplitude", "phase"])
    tasks = space.sample(1000, np.random.default_rng(0))
    assert tasks.shape == (1000, 2) and np.all(space.contains(tasks))
    assert tasks[:, 0].min() < 0.2 and tasks[:, 0].max() > 4.9
    unit = space.to_unit(tasks)
    assert unit.min() >= 0 and unit.max() <= 1
    assert np.allclose(space.from_unit(unit), tasks)
    assert np.array_equal(space.sample(5, np.random.default_rng(3)),
                          space.sample(5, np.random.default_rng(3)))


def test_check_accepts_lists_tensors_and_single_tasks():
    space = pdts.Box([0.0, 0.0], [1.0, 1.0])
    assert space.check([0.5, 0.5]).shape == (1, 2)
    assert space.check(torch.tensor([[0.1, 0.2]])).dtype == np.float64


def test_finite_space_pool_is_distinct_rows():
    table = np.random.default_rng(0).random((10, 3))
    space = pdts.FiniteSpace(table, names=["x", "y", "z"])
    pool = space.sample_pool(64, np.random.default_rng(0))
    assert pool.shape == (10, 3) and len(np.unique(pool, axis=0)) == 10
    assert np.all(space.contains(space.sample(50, np.random.default_rng(1))))
    assert not space.contains(np.full((1, 3), 7.0))[0]


@pytest.mark.parametrize("space", [pdts.Box([0.0], [2.0], names=["v"]),
                                   pdts.FiniteSpace([[0.0, 1.0], [2.0, 3.0]])])
def test_config_round_trip(space):
    rebuilt = space_from_config(space.to_config())
    assert rebuilt.to_config() == space.to_config()


def test_a_single_string_names_the_axis_of_a_1d_box():
    assert pdts.Box([0.0], [1.0], names="mass").names == ("mass",)
    with pytest.raises(pdts.InputDataError, match="got the string 'ab'"):
        pdts.Box([0.0, 0.0], [1.0, 1.0], names="ab")


def test_check_turns_an_empty_list_into_an_empty_batch():
    space = pdts.Box([0.0, 0.0], [1.0, 1.0])
    assert space.check([]).shape == (0, 2)
    assert space.check(np.zeros((0, 2))).shape == (0, 2)


def test_finite_space_membership_is_exact_row_equality():
    rng = np.random.default_rng(0)
    table = rng.integers(-3, 4, size=(200, 3)).astype(float)
    table = np.unique(table, axis=0)
    space = pdts.FiniteSpace(table)
    queries = np.vstack([table[rng.integers(0, len(table), 50)],
                         rng.integers(-4, 5, size=(200, 3)).astype(float), table[:3] + 1e-12])
    expected = (queries[:, None, :] == table[None, :, :]).all(-1).any(1)  # brute force
    assert np.array_equal(space.contains(queries), expected)
    assert 0 < expected.sum() < len(queries)
    signed_zero = pdts.FiniteSpace([[0.0, 1.0], [2.0, 3.0]])
    assert signed_zero.contains(np.array([[-0.0, 1.0]]))[0]  # -0.0 == 0.0


def test_finite_space_rejects_repeated_rows_naming_them():
    with pytest.raises(pdts.InputDataError, match=r"row 3 repeats row 1.*\(2 repeated row"):
        pdts.FiniteSpace([[0.0], [1.0], [2.0], [1.0], [2.0]])


FEATURES = np.random.default_rng(5).normal(size=(50, 3)) * [1.0, 10.0, 100.0]


def test_indexed_space_samples_ids_and_checks_membership():
    space = pdts.IndexedSpace(50, features=FEATURES, name="level")
    tasks = space.sample(200, np.random.default_rng(0))
    assert tasks.shape == (200, 1) and tasks.dtype == np.float64
    assert set(np.unique(tasks)) <= set(range(50)) and len(np.unique(tasks)) > 40
    pool = space.sample_pool(64, np.random.default_rng(0))
    assert pool.shape == (50, 1) and len(np.unique(pool)) == 50  # capped at m, distinct
    small = space.sample_pool(10, np.random.default_rng(1))
    assert small.shape == (10, 1) and len(np.unique(small)) == 10
    assert np.array_equal(space.check(np.array([[3], [7]])), [[3.0], [7.0]])  # int ids
    assert np.array_equal(space.contains(np.array([[0.0], [49.0], [50.0], [-1.0], [2.5]])),
                          [True, True, False, False, False])
    with pytest.raises(pdts.InputDataError, match=r"`tasks` must lie in the task space.*row 1"):
        space.check([[1.0], [2.5]])


def test_indexed_space_features_drive_unit_coordinates():
    ids = np.arange(100, 150)[::-1]  # arbitrary, unsorted ids
    space = pdts.IndexedSpace(ids, features=FEATURES)
    assert space.dim == 1 and space.feature_dim == 3
    query = np.array([[149.0], [100.0], [120.0]])
    rows = [0, 49, 29]  # positions of those ids in `ids`
    assert np.array_equal(space.features(query), FEATURES[rows])
    low, high = FEATURES.min(0), FEATURES.max(0)
    assert np.allclose(space.to_unit(query), (FEATURES[rows] - low) / (high - low))
    unit = space.to_unit(space.sample(500, np.random.default_rng(0)))
    assert unit.min() >= 0 and unit.max() <= 1
    assert np.array_equal(space.from_unit(space.to_unit(query)), query)


def test_indexed_space_without_features_scales_the_id():
    space = pdts.IndexedSpace([10, 30, 20])
    assert space.feature_dim == 1
    assert np.allclose(space.to_unit([[10.0], [20.0], [30.0]]).ravel(), [0.0, 0.5, 1.0])
    assert np.array_equal(space.from_unit([[0.4], [0.9]]), [[20.0], [30.0]])
    assert not space.contains(np.array([[15.0]]))[0]


def test_indexed_space_config_is_a_fingerprint_not_the_data():
    big = np.random.default_rng(0).random((100_000, 4))
    space = pdts.IndexedSpace(100_000, features=big)
    config = space.to_config()
    assert len(json.dumps(config)) < 500
    assert config["fingerprint"] == space.fingerprint
    assert pdts.IndexedSpace(100_000, features=big.copy()).fingerprint == space.fingerprint
    changed = big.copy()
    changed[123, 2] += 1e-9
    other = pdts.IndexedSpace(100_000, features=changed)
    assert other.fingerprint != space.fingerprint
    assert space.matches_config(config) and not other.matches_config(config)
    assert pdts.IndexedSpace(100_000).fingerprint != space.fingerprint
    with pytest.raises(pdts.InputDataError, match="cannot be rebuilt from its config alone"):
        space_from_config(config)


def test_indexed_space_scales_to_a_million_ids():
    space = pdts.IndexedSpace(1_000_000)
    rng = np.random.default_rng(0)
    pool = space.sample_pool(4096, rng)
    assert pool.shape == (4096, 1) and len(np.unique(pool)) == 4096
    assert space.check(pool).shape == (4096, 1)
    assert np.allclose(space.to_unit(pool), pool / 999_999)


@pytest.mark.parametrize("space", [pdts.IndexedSpace(10), pdts.IndexedSpace(10, np.eye(10))])
def test_indexed_space_lookups_reject_unknown_ids(space):
    for lookup in (space.features, space.to_unit):
        with pytest.raises(pdts.InputDataError, match="`tasks` must lie in the task space"):
            lookup([[3.0], [10.0]])
