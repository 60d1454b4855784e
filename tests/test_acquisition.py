import numpy as np
import torch

import pdts
from pdts.risk_learner import RiskLearner, RiskLearnerConfig


def _model():
    model = RiskLearner(2, RiskLearnerConfig(), torch.Generator().manual_seed(0))
    x = np.random.default_rng(0).random((16, 2))
    model.fit(x, x.sum(1), torch.Generator().manual_seed(0))
    return model


def test_ucb_is_mean_plus_k_std_of_joint_draws():
    model, x = _model(), np.random.default_rng(1).random((30, 2))
    draws = model.sample_risks(x, 20, torch.Generator().manual_seed(7)).double()
    expected = draws.mean(0) + 3.0 * draws.std(0)
    got = pdts.UpperConfidenceBound(1.0, 3.0, 20)(model, x, torch.Generator().manual_seed(7))
    assert np.allclose(got, expected.numpy(), atol=1e-6)


def test_posterior_sampling_is_one_draw():
    model, x = _model(), np.random.default_rng(1).random((30, 2))
    draw = model.sample_risks(x, 1, torch.Generator().manual_seed(7))[0].double().numpy()
    got = pdts.PosteriorSampling()(model, x, torch.Generator().manual_seed(7))
    assert np.allclose(got, draw)
    other = pdts.PosteriorSampling()(model, x, torch.Generator().manual_seed(8))
    assert not np.allclose(got, other)  # a different z is a different function


def test_posterior_mean():
    model, x = _model(), np.random.default_rng(1).random((30, 2))
    draws = model.sample_risks(x, 20, torch.Generator().manual_seed(7))
    got = pdts.PosteriorMean(20)(model, x, torch.Generator().manual_seed(7))
    assert np.allclose(got, draws.mean(0).numpy(), atol=1e-6)
