import numpy as np
import pytest
import torch

import pdts
from pdts.risk_models.neural_process import RiskLearner, RiskLearnerConfig, _gaussian_kl


def _surface(u):
    return np.sin(3 * u[:, 0]) + 2 * (u[:, 1] - 0.3) ** 2


def test_learns_to_rank_a_smooth_surface():
    model = RiskLearner(2, RiskLearnerConfig.dr(), torch.Generator().manual_seed(0))
    gen, rng = torch.Generator().manual_seed(1), np.random.default_rng(0)
    for _ in range(200):
        x = rng.random((32, 2))
        model.fit(x, _surface(x), gen)
    held_out = rng.random((500, 2))
    predicted = model.sample_risks(held_out, 20, gen).mean(0).numpy()
    assert pdts.pearson(predicted, _surface(held_out)) > 0.8


def test_untrained_model_does_not_rank():
    # the learning test above must be able to fail: an untrained model is no oracle
    model = RiskLearner(2, RiskLearnerConfig.dr(), torch.Generator().manual_seed(0))
    held_out = np.random.default_rng(0).random((500, 2))
    predicted = model.sample_risks(held_out, 20, torch.Generator().manual_seed(1)).mean(0)
    assert abs(pdts.pearson(predicted.numpy(), _surface(held_out))) < 0.8


def test_prior_is_previous_posterior_and_acquisition_reencodes_last_batch():
    model = RiskLearner(2, RiskLearnerConfig(), torch.Generator().manual_seed(0))
    gen = torch.Generator().manual_seed(0)
    mu0, sigma0 = model.posterior()
    assert torch.equal(mu0, torch.zeros(10)) and torch.equal(sigma0, torch.ones(10))
    x = np.random.default_rng(0).random((16, 2))
    y = _surface(x)
    with torch.no_grad():
        mu_before, sigma_before = model.net.encode(torch.tensor(x, dtype=torch.float32),
                                                   torch.tensor(y, dtype=torch.float32))
    model.fit(x, y, gen)
    # prior <- the posterior computed before this step's update
    assert torch.allclose(model.prior_mu, mu_before) and torch.allclose(model.prior_sigma,
                                                                        sigma_before)
    # acquisition posterior: the last batch re-encoded with the updated weights
    mu, sigma = model.posterior()
    with torch.no_grad():
        expected = model.net.encode(torch.tensor(x, dtype=torch.float32),
                                    torch.tensor(y, dtype=torch.float32))
    assert torch.allclose(mu, expected[0]) and not torch.allclose(mu, mu_before)
    assert torch.all((sigma > 0.1) & (sigma < 1.0))


def test_joint_draw_shares_one_z_across_candidates():
    model = RiskLearner(1, RiskLearnerConfig(), torch.Generator().manual_seed(0))
    x = np.linspace(0, 1, 7)[:, None]
    a = model.sample_risks(x, 3, torch.Generator().manual_seed(5))
    b = torch.cat([model.sample_risks(x[i:i + 1], 3, torch.Generator().manual_seed(5))
                   for i in range(7)], dim=1)
    assert a.shape == (3, 7) and torch.allclose(a, b)  # same z per row, whatever the candidates
    chunked = model.sample_risks(x, 3, torch.Generator().manual_seed(5), chunk_size=2)
    assert torch.allclose(a, chunked)


def test_split_decoder_equals_concatenated_linear():
    net = RiskLearner(3, RiskLearnerConfig(), torch.Generator().manual_seed(0)).net
    x, z = torch.rand(5, 3), torch.randn(2, 10)
    w = torch.cat([net.decoder_x.weight, net.decoder_z.weight], dim=1)
    joint = torch.cat([x[None].expand(2, 5, 3), z[:, None].expand(2, 5, 10)], dim=-1)
    hidden = torch.relu(joint @ w.T + net.decoder_x.bias)
    expected = net.decoder_head(net.decoder_body(hidden)).squeeze(-1)
    assert torch.allclose(net.decode(x, z), expected, atol=1e-6)


def test_kl_matches_torch_distributions():
    mu_q, s_q, mu_p, s_p = torch.randn(4), torch.rand(4) + 0.1, torch.randn(4), torch.rand(4) + 0.1
    q = torch.distributions.Normal(mu_q, s_q)
    p = torch.distributions.Normal(mu_p, s_p)
    expected = torch.distributions.kl_divergence(q, p).sum()
    assert torch.allclose(_gaussian_kl(mu_q, s_q, mu_p, s_p), expected, atol=1e-5)


@pytest.mark.parametrize("reconstruction", ["mc_mean_sum", "mean"])
def test_reconstruction_variants_train(reconstruction):
    cfg = RiskLearnerConfig(reconstruction=reconstruction, lr=5e-3, z_samples=4)
    model = RiskLearner(2, cfg, torch.Generator().manual_seed(0))
    gen, rng = torch.Generator().manual_seed(0), np.random.default_rng(0)
    x = rng.random((16, 2))
    first = model.fit(x, _surface(x), gen)["recon"]
    for _ in range(100):
        last = model.fit(x, _surface(x), gen)["recon"]
    assert last < first


def test_zscore_labels():
    model = RiskLearner(1, RiskLearnerConfig.dr(), torch.Generator().manual_seed(0))
    y = model.normalise_labels(torch.tensor([1.0, 2.0, 3.0, 10.0]))
    assert abs(float(y.mean())) < 1e-6 and abs(float(y.std()) - 1) < 1e-5


def test_config_validation_names_the_setting():
    with pytest.raises(pdts.InputDataError, match="reconstruction"):
        RiskLearnerConfig(reconstruction="median")
    with pytest.raises(pdts.InputDataError, match="lr"):
        RiskLearnerConfig(lr=0.0)
    with pytest.raises(pdts.UnknownNameError, match="hiden"):
        RiskLearnerConfig.from_settings({"hiden": 3})
