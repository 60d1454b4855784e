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
