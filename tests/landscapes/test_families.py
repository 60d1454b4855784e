import numpy as np
import pytest

from pdts.errors import InputDataError, UnknownNameError
from pdts.landscapes import available_families, get_family
from pdts.landscapes.families import _build
from pdts.spaces import Box, FiniteSpace

FAMILIES = available_families()


def _unit_grid(n: int = 201) -> np.ndarray:
    axis = np.linspace(0.0, 1.0, n)
    return np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)


def test_at_least_ten_families_with_distinct_names():
    assert len(FAMILIES) >= 10 and len(set(FAMILIES)) == len(FAMILIES)


@pytest.mark.parametrize("name", FAMILIES)
def test_risk_is_finite_and_nonnegative(name):
    family = get_family(name)
    for tasks in (family.heldout, family.space.sample(500, np.random.default_rng(3))):
        risk = family.base_risk(tasks)
        assert risk.shape == (tasks.shape[0],)
        assert np.all(np.isfinite(risk)) and np.all(risk >= 0)
        assert risk.std() > 0  # a flat landscape would measure nothing


@pytest.mark.parametrize("name", FAMILIES)
def test_heldout_set_is_fixed_by_the_family_seed(name):
    fresh = _build(name)  # a new object, not the cached one
    np.testing.assert_array_equal(fresh.heldout, get_family(name).heldout)
    assert np.all(fresh.space.contains(fresh.heldout))


def test_heldout_sets_differ_between_families():
    assert not np.array_equal(get_family("narrow_bump").heldout, get_family("wide_bump").heldout)


@pytest.mark.parametrize("name", ["narrow_bump", "wide_bump", "multimodal", "boundary",
                                  "two_regions"])
def test_maximum_is_where_stated(name):
    family = get_family(name)
    grid = _unit_grid()
    risk = family.base_risk(family.space.from_unit(grid))
    np.testing.assert_allclose(grid[np.argmax(risk)], family.structure["argmax"], atol=0.011)


def test_narrow_bump_is_narrow_and_wide_bump_is_wide():
    grid = _unit_grid(101)
    hard = {}
    for name in ("narrow_bump", "wide_bump"):
        family = get_family(name)
        risk = family.base_risk(family.space.from_unit(grid))
        hard[name] = np.mean(risk > 0.5 * risk.max())
    assert hard["narrow_bump"] < 0.02 < 0.1 < hard["wide_bump"]


def test_ridge_is_high_on_its_crest_and_low_off_it():
    family = get_family("ridge")
    u0 = np.linspace(0.0, 1.0, 50)
    crest = 0.5 + 0.25 * np.sin(2 * np.pi * u0)
    on = family.base_risk(family.space.from_unit(np.stack([u0, crest], 1)))
    off = family.base_risk(family.space.from_unit(np.stack([u0, crest + 0.15], 1)))
    assert np.all(on > off + 0.3)
    assert np.argmax(on) == len(u0) - 1  # rises along u0


def test_cliff_is_a_flat_square_with_sheer_edges():
    family = get_family("cliff")
    inside = family.space.from_unit(np.array([[0.56, 0.16], [0.65, 0.25], [0.74, 0.34]]))
    outside = family.space.from_unit(np.array([[0.54, 0.25], [0.76, 0.25], [0.65, 0.36]]))
    assert np.all(family.base_risk(inside) >= 1.0) and np.all(family.base_risk(outside) < 0.2)


def test_multimodal_has_a_local_maximum_at_every_stated_mode():
    family = get_family("multimodal")
    for center in family.structure["modes"]:
        c = np.asarray(center)
        ring = c + 0.02 * np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1]])
        r_center = family.base_risk(family.space.from_unit(c[None]))[0]
        assert np.all(family.base_risk(family.space.from_unit(ring)) < r_center)


def test_sparse_8d_ignores_six_identifiers():
    family = get_family("sparse_8d")
    assert family.space.dim == 8 and family.structure["relevant"] == (2, 5)
    rng = np.random.default_rng(0)
    tasks = family.space.sample(200, rng)
    shuffled = rng.random(tasks.shape)
    shuffled[:, [2, 5]] = tasks[:, [2, 5]]
    np.testing.assert_array_equal(family.base_risk(tasks), family.base_risk(shuffled))
    moved = tasks.copy()
    moved[:, 2] = rng.random(200)
    assert not np.allclose(family.base_risk(tasks), family.base_risk(moved))


def test_sparse_8d_is_two_regions_on_its_relevant_dims():
    two, sparse = get_family("two_regions"), get_family("sparse_8d")
    unit = _unit_grid(21)
    tasks8 = np.full((unit.shape[0], 8), 0.5)
    tasks8[:, [2, 5]] = unit
    np.testing.assert_allclose(sparse.base_risk(tasks8), two.base_risk(two.space.from_unit(unit)))


@pytest.mark.parametrize("name,factor", [("scaled_1e-3", 1e-3), ("scaled_1e3", 1e3)])
def test_scaled_families_are_exact_multiples(name, factor):
    base, scaled = get_family("two_regions"), get_family(name)
    tasks = base.space.sample(300, np.random.default_rng(1))
    np.testing.assert_array_equal(scaled.base_risk(tasks), factor * base.base_risk(tasks))
    np.testing.assert_array_equal(scaled.heldout, base.heldout)
    truth = base.base_risk(tasks)
    observed = base.noise(truth, np.random.default_rng(5))
    observed_scaled = scaled.noise(factor * truth, np.random.default_rng(5))
    np.testing.assert_allclose(observed_scaled, factor * observed, rtol=1e-12)


def test_heavy_tailed_noise_has_heavy_tails_and_default_noise_does_not():
    rng = np.random.default_rng(0)
    zeros = np.zeros(100_000)
    heavy = get_family("heavy_tailed").noise(zeros, rng)
    gauss = get_family("two_regions").noise(zeros, rng)
    assert np.abs(heavy).max() > 100 * get_family("heavy_tailed").noise.scale
    assert np.abs(gauss).max() < 6 * get_family("two_regions").noise.scale


def test_very_noisy_noise_is_as_large_as_stated():
    family = get_family("very_noisy")
    draws = family.noise(np.zeros(50_000), np.random.default_rng(0))
    assert abs(draws.std() - 0.5) < 0.01
    assert family.noise.scale > 0.4 * (family.base_risk(family.heldout).max())


def test_pool_is_a_finite_table_with_item_difficulty():
    family = get_family("pool")
    assert isinstance(family.space, FiniteSpace) and family.is_finite
    np.testing.assert_array_equal(family.heldout, family.space.table)
    risk = family.base_risk(family.heldout)
    effect = family.structure["item_effect"]
    # the item effect is not a function of the features: near-identical rows differ in risk
    table = family.space.to_unit(family.heldout)
    d = ((table[:, None] - table[None]) ** 2).sum(-1) + np.eye(len(table)) * 9
    nearest = d.argmin(1)
    assert np.mean(np.abs(risk - risk[nearest]) > 0.1) > 0.1
    assert np.corrcoef(risk, effect)[0, 1] > 0.3
    with pytest.raises(InputDataError, match="rows of the pool"):
        family.base_risk(np.full((1, 3), 0.123456))


def test_box_families_have_box_spaces():
    for name in FAMILIES:
        assert isinstance(get_family(name).space, Box) != get_family(name).is_finite


def test_unknown_family_is_a_clear_error():
    with pytest.raises(UnknownNameError, match="`family` must be one of"):
        get_family("nope")


def test_pool_ids_is_the_pool_as_an_indexed_space():
    from pdts.spaces import IndexedSpace

    pool, ids = get_family("pool"), get_family("pool_ids")
    assert isinstance(ids.space, IndexedSpace) and ids.space.dim == 1 and ids.is_finite
    np.testing.assert_array_equal(ids.heldout[:, 0], np.arange(500))
    np.testing.assert_array_equal(ids.base_risk(ids.heldout), pool.base_risk(pool.heldout))
    np.testing.assert_array_equal(ids.space.to_unit(ids.heldout), pool.space.to_unit(pool.heldout))
    with pytest.raises(InputDataError):
        ids.base_risk(np.array([[500.0]]))


def test_items_have_their_own_risks_and_learning_is_per_item():
    from pdts.landscapes import SimulatedLearner

    family = get_family("items")
    risk = family.base_risk(family.heldout)
    assert family.heldout.shape == (2000, 1) and np.quantile(risk, 0.99) > 4 * np.median(risk)
    learner = SimulatedLearner(family)
    learner.train(np.array([[7.0]]), np.ones(1))
    changed = np.flatnonzero(learner.heldout_risk() != learner.heldout_base)
    np.testing.assert_array_equal(changed, [7])
