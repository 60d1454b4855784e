"""The random-feature model's own behaviour (the shared contract is in test_conformance.py)."""

import numpy as np
import pytest
import torch

from pdts.risk_models._kernel import (
    MIN_NOISE, Hyper, _objective_grad, _prior, fit_hyper, neg_log_posterior, squared_differences,
)
from pdts.risk_models.random_features import RandomFeatureModel


def _fed(model, batches, predict_first):
    gen = torch.Generator().manual_seed(0)
    for x, y in batches:
        if predict_first:
            model.predict_mean(x)
        model.update(x, y, gen)
    return model.state_dict()


def test_reusing_the_predicted_batch_features_changes_nothing():
    rng = np.random.default_rng(0)
    batches = [(rng.random((16, 2)), rng.normal(size=16)) for _ in range(40)]
    plain = _fed(RandomFeatureModel(2, seed=1), batches, predict_first=False)
    cached = _fed(RandomFeatureModel(2, seed=1), batches, predict_first=True)
    for key in ("s_pp", "s_p", "s_py", "x", "y"):
        np.testing.assert_array_equal(plain[key], cached[key])
    assert plain["hyper"] == cached["hyper"]


def test_a_batch_changed_in_place_after_predict_is_not_mistaken_for_it():
    model, fresh = RandomFeatureModel(2, seed=1), RandomFeatureModel(2, seed=1)
    gen = torch.Generator().manual_seed(0)
    x = np.random.default_rng(0).random((16, 2))
    model.predict_mean(x)
    x[:] = 1.0 - x  # the caller reuses its buffer
    model.update(x, x[:, 0], gen)
    fresh.update(x.copy(), x[:, 0], torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(model.state_dict()["s_pp"], fresh.state_dict()["s_pp"])


@pytest.mark.parametrize("dim", [2, 5])
def test_fit_hyper_lowers_the_objective_and_finds_the_relevant_input(dim):
    rng = np.random.default_rng(dim)
    x = rng.random((120, dim))
    y = np.sin(6.0 * x[:, 0]) + 0.05 * rng.normal(size=120)  # only input 0 matters
    y = (y - y.mean()) / y.std()
    start = Hyper.initial(dim)
    fitted = fit_hyper(x, y, start, steps=200)
    assert neg_log_posterior(x, y, fitted) < neg_log_posterior(x, y, start) - 0.1
    assert fitted.lengthscale[0] < 0.5 * fitted.lengthscale[1:].min()
    assert fitted.noise < 0.05


@pytest.mark.parametrize("dim", [1, 3, 8])
def test_the_refit_gradient_is_the_objective_s_derivative(dim):
    rng = np.random.default_rng(dim)
    n = 40
    x = rng.random((n, dim))
    y = np.sin(4.0 * x[:, 0]) + 0.2 * rng.normal(size=n)
    y = (y - y.mean()) / y.std()
    scale = 1.0 + 3.0 * rng.random(n)  # recency-weighted noise
    theta = np.log(np.concatenate([0.2 + rng.random(dim), [1.3, 0.08]]))

    def objective(t):
        values = np.exp(t)
        hyper = Hyper(values[:dim], float(values[dim]), float(values[dim + 1]) + MIN_NOISE)
        return neg_log_posterior(x, y, hyper, noise_scale=scale)

    grad = _objective_grad(theta, squared_differences(x), y, scale, np.empty((n, n)),
                           _prior(dim))
    h = 1e-6
    numeric = [(objective(theta + h * e) - objective(theta - h * e)) / (2 * h)
               for e in np.eye(dim + 2)]
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-8)


def test_fit_hyper_weights_old_points_as_noisier():
    rng = np.random.default_rng(0)
    x = rng.random((60, 2))
    y = np.where(np.arange(60) < 30, 3.0, -3.0) * x[:, 0] + 0.1 * rng.normal(size=60)
    y = (y - y.mean()) / y.std()
    even = fit_hyper(x, y, Hyper.initial(2), steps=100)
    recent = fit_hyper(x, y, Hyper.initial(2), steps=100,
                       noise_scale=np.where(np.arange(60) < 30, 100.0, 1.0))
    # two contradicting halves look like noise, unless the old half is discounted
    assert recent.noise < even.noise
