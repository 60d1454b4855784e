"""The library defaults of the model-based samplers (`pdts.samplers.model_based`)."""

import numpy as np
import pytest

import pdts
from pdts.samplers.model_based import DEFAULT_GAMMA, FINITE_POOL_GAMMA


@pytest.mark.parametrize("name", ["pdts", "mpts+d"])
def test_diversity_defaults_are_rank_scores_min_distance_and_gamma_half_on_boxes(name):
    space = pdts.Box([0.0, 0.0], [1.0, 1.0])
    selector = pdts.make_sampler(name, space, batch_size=4, seed=0).selector
    assert (selector.score_transform, selector.gamma, selector.objective) == ("rank", 0.5, "min")
    assert DEFAULT_GAMMA == 0.5


@pytest.mark.parametrize("name", ["pdts", "mpts+d"])
def test_finite_pools_with_features_default_to_no_distance_term(name):
    features = np.random.default_rng(0).random((50, 3))
    for space in (pdts.IndexedSpace(50, features=features), pdts.FiniteSpace(features)):
        sampler = pdts.make_sampler(name, space, batch_size=4, seed=0)
        assert sampler.selector.gamma == FINITE_POOL_GAMMA == 0.0
        assert pdts.make_sampler(name, space, batch_size=4, seed=0,
                                 gamma=0.5).selector.gamma == 0.5


@pytest.mark.parametrize("name", ["pdts", "mpts+d"])
def test_ids_without_features_get_no_diversity_unless_asked(name):
    bare = pdts.IndexedSpace(50)
    assert pdts.make_sampler(name, bare, batch_size=4, seed=0).selector.gamma == 0.0
    assert pdts.make_sampler(name, bare, batch_size=4, seed=0, gamma=3.0).selector.gamma == 3.0


@pytest.mark.parametrize("name", ["pdts", "mpts"])
def test_finite_pools_with_features_shrink_items_toward_a_random_feature_prior(name):
    from pdts.risk_models import PerItemModel, RandomFeatureModel
    features = np.random.default_rng(0).random((50, 3))
    for space in (pdts.IndexedSpace(50, features=features), pdts.FiniteSpace(features)):
        model = pdts.make_sampler(name, space, batch_size=4, seed=0).model
        assert isinstance(model, PerItemModel)
        assert isinstance(model.prior_model, RandomFeatureModel) and model.prior_model.dim == 3
        # the user's settings win, and `prior_model=None` is the linear prior of before
        linear = pdts.make_sampler(name, space, batch_size=4, seed=0,
                                   risk_model_settings={"prior_model": None}).model
        assert linear.prior_model is None
        tuned = pdts.make_sampler(name, space, batch_size=4, seed=0,
                                  risk_model_settings={"half_life": 500.0}).model
        assert tuned.half_life == 500.0 and isinstance(tuned.prior_model, RandomFeatureModel)
    bare = pdts.make_sampler(name, pdts.IndexedSpace(50), batch_size=4, seed=0).model
    assert isinstance(bare, PerItemModel) and bare.prior_model is None
    box = pdts.make_sampler(name, pdts.Box([0.0], [1.0]), batch_size=4, seed=0).model
    assert isinstance(box, RandomFeatureModel)


def test_default_pool_sampler_is_reproducible_and_resumes_exactly():
    features = np.random.default_rng(0).random((200, 3))
    space = pdts.FiniteSpace(features)

    def risks(tasks):
        return (tasks[:, 0] > 0.7) + 0.1 * tasks[:, 1]

    runs = []
    for _ in range(2):
        sampler = pdts.make_sampler("pdts", space, batch_size=8, seed=3)
        batches = []
        for _ in range(6):
            tasks = sampler.sample()
            sampler.update(tasks, risks(tasks))
            batches.append(tasks)
        runs.append((sampler, batches))
    np.testing.assert_array_equal(np.concatenate(runs[0][1]), np.concatenate(runs[1][1]))
    state = runs[0][0].state_dict()
    resumed = pdts.make_sampler("pdts", space, batch_size=8, seed=99)
    resumed.load_state_dict(state)
    np.testing.assert_array_equal(resumed.sample(), runs[0][0].sample())


def test_default_pdts_picks_do_not_depend_on_the_label_scale():
    # rank scores: the same draws on any label scale select the same batch (the risk model's
    # standardisation makes its draws scale-free; the ranks make the selection so too)
    space = pdts.Box([0.0, 0.0], [1.0, 1.0])
    rng = np.random.default_rng(0)
    tasks = [space.sample(8, rng) for _ in range(5)]
    picks = []
    for scale in (1e-3, 1.0, 1e3):
        sampler = pdts.make_sampler("pdts", space, batch_size=8, seed=1)
        for t in tasks:
            sampler.update(t, scale * (t[:, 0] - t[:, 1]) ** 2)
        picks.append(sampler.sample())
    np.testing.assert_allclose(picks[0], picks[1])
    np.testing.assert_allclose(picks[0], picks[2])


def test_default_selection_spreads_the_batch_over_a_hard_band_instead_of_its_ends():
    # risk grows with x: the hard region is the band along x = 1. The default greedy covers the
    # whole band; the sum-of-distances greedy (the old default) clusters at its two corners
    gaps = {}
    for objective, gamma in (("min", None), ("sum", 2.0)):
        widest = []
        for seed in range(10):
            rng = np.random.default_rng(seed)
            pool = rng.random((1024, 2))
            scores = pool[:, 0] + 0.05 * rng.normal(size=1024)
            sampler = pdts.make_sampler("pdts", pdts.Box([0.0, 0.0], [1.0, 1.0]), batch_size=16,
                                        seed=0, objective=objective,
                                        **({} if gamma is None else {"gamma": gamma}))
            picks = sampler.selector(pool, pool, scores, 16)
            y = np.sort(pool[picks, 1])
            widest.append(float(np.diff(np.concatenate([[0.0], y, [1.0]])).max()))
            assert np.median(pool[picks, 0]) > 0.9  # mostly hard tasks
        gaps[objective] = np.mean(widest)
    assert gaps["min"] < 0.2 < gaps["sum"]
