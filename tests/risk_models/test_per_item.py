import io

import numpy as np
import pytest
import torch

import pdts
from pdts.errors import InputDataError, UnknownNameError
from pdts.risk_models.ensemble import DeepEnsemble
from pdts.risk_models.per_item import PerItemModel
from pdts.risk_models.random_features import RandomFeatureModel


def _pool(n=2000, d=4, seed=0):
    """Items whose risk is a smooth function of their features plus an item effect."""
    rng = np.random.default_rng(seed)
    features = np.round(rng.random((n, d)), 3)
    features = np.unique(features, axis=0)
    smooth = 2 * features[:, 0] - features[:, 1] + np.sin(3 * features[:, 2])
    return features, smooth + 0.3 * rng.standard_normal(features.shape[0]), smooth


def _train(model, features, truth, updates, *, batch=32, noise=0.1, seed=1, scale=1.0,
           offset=0.0):
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    for _ in range(updates):
        ids = rng.integers(0, features.shape[0], batch)
        risks = truth[ids] + noise * rng.standard_normal(batch)
        model.update(features[ids], offset + scale * risks, gen)
    return gen


def _seen_unseen(model, features):
    seen = np.array([row.tobytes() in model._index for row in features])
    return seen, ~seen


def test_posterior_mean_tracks_the_truth_on_seen_and_unseen_items():
    features, truth, smooth = _pool()
    model = PerItemModel(4)
    gen = _train(model, features, truth, 40)
    mean, std = model.predict(features, gen)
    seen, unseen = _seen_unseen(model, features)
    assert seen.sum() > 500 and unseen.sum() > 200
    # measured 0.99 (seen) and 0.92 (unseen, against the feature part it can know)
    assert pdts.pearson(mean[seen], truth[seen]) > 0.9
    assert pdts.pearson(mean[unseen], smooth[unseen]) > 0.8
    # an item evaluated again and again is surer than one never evaluated
    assert np.median(std[seen]) < np.median(std[unseen])
    # the draws agree with the closed form
    draws = model.sample(features, 400, gen).numpy()
    assert np.corrcoef(draws.mean(0), mean)[0, 1] > 0.95


def test_an_untrained_model_does_not_rank():
    # the learning test above must be able to fail: before data every item looks the same
    features, _, _ = _pool()
    mean, std = PerItemModel(4).predict(features, torch.Generator().manual_seed(0))
    assert np.all(mean == mean[0]) and np.all(std > 0)


def test_predictions_follow_a_change_of_truth_within_the_half_life():
    features, truth, _ = _pool(n=300)
    half_life = 400
    model = PerItemModel(4, half_life=half_life)
    gen = _train(model, features, truth, 100)
    flipped = -truth
    # two half-lives of evaluations under the new truth: it holds 3/4 of the weight
    _train(model, features, flipped, 2 * half_life // 32, seed=2)
    mean, _ = model.predict(features, gen)
    assert pdts.pearson(mean, flipped) > 0.5
    slow = PerItemModel(4, half_life=100 * half_life)
    _train(slow, features, truth, 100)
    _train(slow, features, flipped, 2 * half_life // 32, seed=2)
    # without forgetting the same evidence does not overturn the old truth
    assert pdts.pearson(slow.predict(features, gen)[0], flipped) < 0.5


def test_a_row_repeated_in_one_call_gets_one_value():
    features, truth, _ = _pool(n=200)
    model = PerItemModel(4)
    _train(model, features, truth, 3)
    seen, unseen = _seen_unseen(model, features)
    rows = np.concatenate([features[seen][:5], features[unseen][:5]])
    x = np.concatenate([rows, rows[::-1], rows])
    x[[0, 2 * len(rows) - 1], 0] = 0.0
    x[-len(rows), 0] = -0.0  # the same feature value, other bytes
    draws = model.sample(x, 7, torch.Generator().manual_seed(0)).numpy()
    k = len(rows)
    np.testing.assert_array_equal(draws[:, :k], draws[:, 2 * k:])
    np.testing.assert_array_equal(draws[:, :k], draws[:, k:2 * k][:, ::-1])
    assert np.unique(draws[0, :k]).size == k


def test_unseen_items_draw_from_a_prior_correlated_through_features():
    model = PerItemModel(2, residual_floor=0.0)
    gen = torch.Generator().manual_seed(0)
    base = np.array([[0.9, 0.9], [0.1, 0.2]])
    near = base + 1e-4
    draws = model.sample(np.concatenate([base, near]), 2000, gen).numpy()
    # regression weights are shared, the item effects are not: near rows correlate, yet are
    # not one item
    assert np.corrcoef(draws[:, 0], draws[:, 2])[0, 1] > 0.5
    assert np.corrcoef(draws[:, 1], draws[:, 3])[0, 1] > 0.3
    assert not np.allclose(draws[:, 0], draws[:, 2])
    # and after learning a linear truth, draws of never-seen items follow it
    rng = np.random.default_rng(0)
    train, fresh = rng.random((500, 2)), rng.random((300, 2))
    for _ in range(30):
        ids = rng.integers(0, 500, 32)
        model.update(train[ids], 3 * train[ids, 0] - train[ids, 1], gen)
    one_draw = model.sample(fresh, 1, gen).numpy()[0]
    assert pdts.pearson(one_draw, 3 * fresh[:, 0] - fresh[:, 1]) > 0.7


def test_random_fourier_prior_learns_a_nonlinear_surface():
    features, truth, smooth = _pool()
    model = PerItemModel(4, features="rff", num_features=32, lengthscale=0.5, seed=3)
    gen = _train(model, features, truth, 100)
    _, unseen = _seen_unseen(model, features)
    mean, _ = model.predict(features, gen)
    assert pdts.pearson(mean[unseen], smooth[unseen]) > 0.8


def test_state_round_trip_gives_identical_draws():
    features, truth, _ = _pool(n=300)
    model = PerItemModel(4, features="rff", num_features=16, seed=1)
    _train(model, features, truth, 10)
    buffer = io.BytesIO()
    torch.save(model.state_dict(), buffer)
    buffer.seek(0)
    other = PerItemModel(4, features="rff", num_features=16, seed=99)
    other.load_state_dict(torch.load(buffer, weights_only=False))
    for step in range(2):
        a = model.sample(features, 3, torch.Generator().manual_seed(step))
        b = other.sample(features, 3, torch.Generator().manual_seed(step))
        assert torch.equal(a, b)
        batch, risks = features[step * 7:step * 7 + 9], truth[step * 7:step * 7 + 9]
        assert model.update(batch, risks, torch.Generator().manual_seed(5)) == other.update(
            batch, risks, torch.Generator().manual_seed(5))
    assert model.num_updates == other.num_updates == 12


def test_same_seed_same_draws_and_no_global_rng():
    features, truth, _ = _pool(n=300)
    torch_state, numpy_state = torch.random.get_rng_state(), np.random.get_state()[1].copy()
    runs = []
    for _ in range(2):
        model = PerItemModel(4, features="rff", seed=7)
        _train(model, features, truth, 5)
        runs.append(model.sample(features, 2, torch.Generator().manual_seed(0)))
    assert torch.equal(*runs)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    np.testing.assert_array_equal(np.random.get_state()[1], numpy_state)


def _corruptions(state):
    def changed(key, value):
        return {**state, key: value}
    stats = state["stats"].clone()
    stats[0, 0] = -1.0
    nan_gram = state["gram"].clone()
    nan_gram[0, 0] = float("nan")
    repeated = state["rows"].clone()
    repeated[1] = repeated[0]
    return {
        "not a dict": [state],
        "missing key": {k: v for k, v in state.items() if k != "stats"},
        "other model": changed("model", "ensemble"),
        "other settings": changed("settings", {**state["settings"], "half_life": 1.0}),
        "wrong shape": changed("gram", state["gram"][:-1]),
        "nan": changed("gram", nan_gram),
        "numpy not tensor": changed("moment", state["moment"].numpy()),
        "negative weight": changed("stats", stats),
        "repeated rows": changed("rows", repeated),
        "stats for other rows": changed("stats", state["stats"][:-1]),
        "future item": changed("evaluations", 0.0),
        "bad counter": changed("num_updates", -1),
        "stray prior": changed("prior_model", {"model": "ensemble"}),
    }


CORRUPTIONS = ("not a dict", "missing key", "other model", "other settings", "wrong shape", "nan",
               "numpy not tensor", "negative weight", "repeated rows", "stats for other rows",
               "future item", "bad counter", "stray prior")


@pytest.mark.parametrize("case", CORRUPTIONS)
def test_corrupted_state_raises_and_leaves_the_model_intact(case):
    features, truth, _ = _pool(n=300)
    model = PerItemModel(4)
    _train(model, features, truth, 5)
    before = model.sample(features, 2, torch.Generator().manual_seed(0))
    with pytest.raises(InputDataError):
        model.load_state_dict(_corruptions(model.state_dict())[case])
    assert torch.equal(model.sample(features, 2, torch.Generator().manual_seed(0)), before)


@pytest.mark.parametrize("scale,offset", [(1e-3, 0.0), (1e3, 1e4), (1.0, 0.0)])
def test_label_scale_does_not_matter(scale, offset):
    features, truth, _ = _pool(n=300)
    reference, scaled = PerItemModel(4), PerItemModel(4)
    gen = _train(reference, features, truth, 20)
    _train(scaled, features, truth, 20, scale=scale, offset=offset)
    a, _ = reference.predict(features, gen)
    b, _ = scaled.predict(features, gen)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_degenerate_inputs_give_finite_outputs():
    gen = torch.Generator().manual_seed(0)
    single = PerItemModel(3)
    single.update([[0.5, 0.5, 0.5]], [7.0], gen)
    assert torch.isfinite(single.sample([[0.5, 0.5, 0.5]], 1, gen)).all()
    constant = PerItemModel(3)
    x = np.random.default_rng(0).random((20, 3))
    for _ in range(5):
        constant.update(x, np.full(20, 3.0), gen)
    mean, std = constant.predict(x, gen)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(std > 0)
    # a later change from a constant is learnt, not clipped away
    for _ in range(5):
        constant.update(x, 3.0 + x[:, 0], gen)
    assert pdts.pearson(constant.predict(x, gen)[0], x[:, 0]) > 0.9


def test_one_absurd_risk_does_not_dominate():
    features, truth, _ = _pool(n=300)
    model = PerItemModel(4)
    gen = _train(model, features, truth, 30)
    model.update(features[:1], [1e12], gen)
    draws = model.sample(features, 5, gen)
    assert torch.isfinite(draws).all() and draws.abs().max() < 20
    assert pdts.pearson(model.predict(features[1:], gen)[0], truth[1:]) > 0.8


def test_another_risk_model_as_prior():
    features, truth, _ = _pool(n=300)
    prior = DeepEnsemble(4, members=3, hidden=8, steps=2, seed=0)
    model = PerItemModel(4, prior_model=prior)
    assert model.settings()["prior_model"]["name"] == "ensemble"
    gen = _train(model, features, truth, 10)
    assert prior.num_updates == 10
    draws = model.sample(features, 3, gen)
    assert draws.shape == (3, features.shape[0]) and torch.isfinite(draws).all()
    other = PerItemModel(4, prior_model=DeepEnsemble(4, members=3, hidden=8, steps=2, seed=1))
    other.load_state_dict(model.state_dict())
    assert torch.equal(other.sample(features, 3, torch.Generator().manual_seed(0)),
                       model.sample(features, 3, torch.Generator().manual_seed(0)))
    with pytest.raises(InputDataError, match="prior_model"):
        PerItemModel(4, prior_model=DeepEnsemble(3))
    with pytest.raises(InputDataError):  # the regression-prior model has no prior state
        PerItemModel(4).load_state_dict({**model.state_dict(),
                                         "settings": PerItemModel(4).settings()})


def test_a_prior_model_by_name_is_built_here_and_seeded_from_the_model_seed():
    features, truth, _ = _pool(n=300)
    seq = np.random.SeedSequence(7)
    model = PerItemModel(4, prior_model="random_features", prior_settings={"num_features": 32},
                         seed=seq)
    assert seq.n_children_spawned == 0  # the caller's sequence is left as it was
    assert isinstance(model.prior_model, RandomFeatureModel)
    assert model.settings()["prior_model"] == {"name": "random_features",
                                               "settings": model.prior_model.settings()}
    assert model.prior_model.num_features == 32
    gen = _train(model, features, truth, 10)
    assert model.prior_model.num_updates == 10
    same = PerItemModel(4, prior_model="random_features", prior_settings={"num_features": 32},
                        seed=np.random.SeedSequence(7))
    _train(same, features, truth, 10)
    assert torch.equal(same.sample(features, 3, torch.Generator().manual_seed(1)),
                       model.sample(features, 3, torch.Generator().manual_seed(1)))
    other_seed = PerItemModel(4, prior_model="random_features",
                              prior_settings={"num_features": 32}, seed=8)
    assert not np.array_equal(other_seed.prior_model.features.omega,
                              model.prior_model.features.omega)
    with pytest.raises(UnknownNameError):
        PerItemModel(4, prior_model="no_such_model")


def test_a_random_feature_prior_finds_a_hard_region_of_the_features_that_a_linear_one_cannot():
    # unseen items inherit the prior's prediction: a bump inside the feature cube is invisible
    # to a linear regression (the landscape suite's pool family, in miniature)
    rng = np.random.default_rng(0)
    features = np.unique(np.round(rng.random((1500, 3)), 3), axis=0)
    bump = np.exp(-((features - 0.5) ** 2).sum(1) / (2 * 0.15**2))
    truth = 3 * bump + 0.2 * rng.standard_normal(features.shape[0])
    seen, unseen = np.arange(0, len(features), 2), np.arange(1, len(features), 2)
    corr = {}
    for prior in (None, "random_features"):
        model = PerItemModel(3, prior_model=prior, seed=0)
        gen = _train(model, features[seen], truth[seen], 40)
        corr[prior] = pdts.pearson(model.predict(features[unseen], gen)[0], bump[unseen])
    assert corr["random_features"] > 0.8 > 0.3 > corr[None]


@pytest.mark.parametrize("call", [
    lambda m, g: m.update(np.zeros((2, 3)), [1.0, 2.0], g),
    lambda m, g: m.update(np.zeros((2, 4)), [1.0], g),
    lambda m, g: m.update(np.zeros((0, 4)), [], g),
    lambda m, g: m.update(np.full((1, 4), np.nan), [1.0], g),
    lambda m, g: m.update(np.zeros((1, 4)), [np.inf], g),
    lambda m, g: m.sample(np.zeros((2, 4)), 0, g),
    lambda m, g: m.sample(np.zeros(4), 1, g),
])
def test_bad_inputs_raise(call):
    with pytest.raises(InputDataError):
        call(PerItemModel(4), torch.Generator().manual_seed(0))


@pytest.mark.parametrize("settings", [
    {"half_life": 0}, {"features": "poly"}, {"num_features": 0}, {"lengthscale": -1.0},
    {"noise_floor": -0.1}, {"clip": 0}, {"prior_model": 3}, {"weight_prior_std": np.nan},
    {"prior_model": "per_item"}, {"prior_settings": {"num_features": 8}},
    {"prior_model": "random_features", "prior_settings": [8]},
    {"item_decay": 1.5}, {"item_decay": -0.1}, {"item_decay": np.nan},
])
def test_bad_settings_raise(settings):
    with pytest.raises(InputDataError):
        PerItemModel(4, **settings)


def test_a_bad_item_decay_is_named_with_its_range():
    with pytest.raises(InputDataError, match=r"item_decay.*\[0, 1\].*1\.5"):
        PerItemModel(4, item_decay=1.5)


@pytest.mark.parametrize("item_decay", [1.0, 0.5, 0.0])
def test_an_items_later_evaluations_count_more_with_item_decay(item_decay):
    """A and B are mirror images (features and data): A evaluated 1 then 0, B 0 then 1. With
    item_decay 1 repeats are averaged and the two posteriors agree; below 1 the later evaluation
    weighs more, so A ends below B; at 0 an item's own mean is its latest evaluation alone."""
    rows = np.array([[1.0, 0.0], [0.0, 1.0]])
    model = PerItemModel(2, half_life=1e12, item_decay=item_decay)
    gen = torch.Generator().manual_seed(0)
    model.update(rows, [1.0, 0.0], gen)
    model.update(rows, [0.0, 1.0], gen)
    mean, std = model.predict(rows, gen)
    if item_decay == 1.0:
        assert mean[0] == pytest.approx(mean[1], abs=1e-9)
    else:
        assert mean[0] < mean[1]
    assert std[0] == pytest.approx(std[1], abs=1e-9)
    own = model._stats[[model._index[r.tobytes()] for r in rows], 2]  # reference-scaled means
    if item_decay == 0.0:
        np.testing.assert_allclose(own, model._winsorise((np.array([0.0, 1.0]) - model._ref[0])
                                                         / model._ref[1]))


def test_item_decay_is_a_setting_that_state_round_trips():
    features, truth, _ = _pool(n=300)
    model = PerItemModel(4, item_decay=0.25)
    gen = _train(model, features, truth, 5)
    assert model.settings()["item_decay"] == 0.25
    other = PerItemModel(4, item_decay=0.25)
    other.load_state_dict(model.state_dict())
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    assert torch.equal(model.sample(features[:50], 2, g1), other.sample(features[:50], 2, g2))
    with pytest.raises(InputDataError, match="settings"):
        PerItemModel(4, item_decay=1.0).load_state_dict(model.state_dict())
