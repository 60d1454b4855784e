"""MAML-TRPO: the policy's densities, conjugate gradient, the TRPO step's guarantees, and the
second-order meta-gradient and Fisher products against finite differences / autograd."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.func import grad, vmap

from pdts.errors import InputDataError
from pdts.metarl.episodes import Episodes
from pdts.metarl.maml_trpo import MAMLTRPO, MAMLSettings, adapt, inner_loss
from pdts.metarl.policy import (
    batched_forward, flatten, forward, init_policy, kl_normal, log_prob, unflatten,
)
from pdts.metarl.trpo import TRPOSettings, conjugate_gradient, trpo_step

K, T, N, O, A = 3, 6, 4, 3, 2


def _episodes(seed: int) -> Episodes:
    g = torch.Generator().manual_seed(seed)
    d = torch.float64
    obs = torch.randn(K, T, N, O, generator=g, dtype=d)
    mask = torch.ones(K, T, N, dtype=d)
    mask[0, 4:, 1] = 0.0  # one trajectory ends early
    rewards = torch.randn(K, T, N, generator=g, dtype=d) * mask
    return Episodes(obs, torch.randn(K, T, N, A, generator=g, dtype=d), rewards, rewards, mask)


def _policy(seed=0):
    return init_policy(O, A, (5, 5), generator=torch.Generator().manual_seed(seed),
                       dtype=torch.float64)


def test_policy_densities_match_torch_distributions():
    params = _policy()
    params["log_std"] = torch.tensor([0.3, -0.4], dtype=torch.float64)
    obs, act = torch.randn(7, O, dtype=torch.float64), torch.randn(7, A, dtype=torch.float64)
    mean, std = forward(params, obs)
    dist = torch.distributions.Normal(mean, std)
    np.testing.assert_allclose(log_prob(params, obs, act).numpy(),
                               dist.log_prob(act).sum(-1).numpy(), atol=1e-12)
    other = torch.distributions.Normal(mean + 0.3, std * 1.5)
    np.testing.assert_allclose(kl_normal(mean, std, mean + 0.3, std * 1.5).numpy(),
                               torch.distributions.kl_divergence(dist, other).sum(-1).numpy(),
                               atol=1e-12)
    np.testing.assert_array_equal(unflatten(flatten(params), params)["w1"], params["w1"])


def test_policy_init_checks_its_arguments():
    gen = torch.Generator().manual_seed(0)
    with pytest.raises(InputDataError, match="obs_dim"):
        init_policy(0, 2, generator=gen)
    with pytest.raises(InputDataError, match="hidden"):
        init_policy(3, 2, [], generator=gen)


def test_conjugate_gradient_solves_a_spd_system():
    g = torch.Generator().manual_seed(0)
    m = torch.randn(6, 6, generator=g, dtype=torch.float64)
    a = m @ m.T + 0.5 * torch.eye(6, dtype=torch.float64)
    b = torch.randn(6, generator=g, dtype=torch.float64)
    x = conjugate_gradient(lambda v: a @ v, b, iters=6)
    np.testing.assert_allclose(x.numpy(), torch.linalg.solve(a, b).numpy(), atol=1e-8)


def test_trpo_step_on_a_quadratic_respects_the_trust_region_and_improves():
    """Loss g.x (linear), KL 0.5 x'Fx: the full natural step lands on KL = max_kl; a loss that
    is nonlinear enough forces backtracking, and the accepted point stays inside the region."""
    g = torch.Generator().manual_seed(1)
    m = torch.randn(4, 4, generator=g, dtype=torch.float64)
    fisher = m @ m.T + torch.eye(4, dtype=torch.float64)
    c = torch.randn(4, generator=g, dtype=torch.float64)
    theta = torch.zeros(4, dtype=torch.float64)
    settings = TRPOSettings(max_kl=0.01, cg_iters=10, cg_damping=0.0)

    def kl(x):
        return 0.5 * (x - theta) @ fisher @ (x - theta)

    def loss(x):
        return c @ x + 40.0 * ((x - theta) ** 2).sum() ** 2  # curvature the model ignores

    result = trpo_step(theta, loss, lambda x: (loss(x), kl(x)), c, lambda v: fisher @ v,
                       settings)
    assert result.accepted and result.loss_after < result.loss_before
    assert float(kl(result.params)) < settings.max_kl
    assert float(kl(result.params)) == pytest.approx(result.kl)
    direction = -torch.linalg.solve(fisher, c)
    cosine = float(result.params @ direction / result.params.norm() / direction.norm())
    assert cosine == pytest.approx(1.0, abs=1e-6)


def test_trpo_step_keeps_the_parameters_when_nothing_improves():
    theta = torch.zeros(2, dtype=torch.float64)
    result = trpo_step(theta, lambda x: (x ** 2).sum(), lambda x: ((x ** 2).sum() + 1, x @ x),
                       torch.ones(2, dtype=torch.float64), lambda v: v, TRPOSettings(ls_steps=3))
    assert not result.accepted and result.backtracks == 3
    np.testing.assert_array_equal(result.params.numpy(), theta.numpy())


def _objective(seed=0, weights=None):
    learner = MAMLTRPO(_policy(seed), MAMLSettings(fast_lr=0.3))
    support, query = _episodes(1), _episodes(2)
    batch = learner.batch(support, query)
    w = torch.ones(K, dtype=torch.float64) if weights is None else weights
    return learner, batch, learner.objective(batch, w)


def test_meta_gradient_is_second_order_and_matches_finite_differences():
    _, batch, obj = _objective(weights=torch.tensor([0.2, 1.0, 1.8], dtype=torch.float64))
    gradient, _ = obj.gradient_and_loss()
    g = torch.Generator().manual_seed(5)
    for _ in range(3):
        v = torch.randn(obj.theta.shape, generator=g, dtype=torch.float64)
        eps = 1e-5
        fd = (obj.loss(obj.theta + eps * v) - obj.loss(obj.theta - eps * v)) / (2 * eps)
        assert float(gradient @ v) == pytest.approx(float(fd), rel=1e-5, abs=1e-9)
    # the first-order approximation (inner gradient treated as a constant) is measurably off
    params = unflatten(obj.theta, obj.like)
    first_order = torch.zeros_like(obj.theta)
    for k in range(K):
        inner = grad(inner_loss)(params, batch.s_obs[k], batch.s_act[k], batch.s_adv[k],
                                 batch.s_mask[k])
        shifted = {key: params[key] - obj.lr * inner[key] for key in params}

        def query_loss(p, k=k):
            logp = log_prob(p, batch.q_obs[k], batch.q_act[k])
            ratio = torch.exp(logp - obj.old_logp[k])
            return -((ratio * batch.q_adv[k] * batch.q_mask[k]).sum(0)
                     / batch.q_mask[k].sum(0)).mean()
        first_order += obj.weights[k] * flatten(grad(query_loss)(shifted))
    assert not torch.allclose(first_order, gradient, rtol=1e-3, atol=1e-6)


def test_fisher_product_matches_autograd_double_backward_and_finite_differences():
    _, _, obj = _objective()
    g = torch.Generator().manual_seed(6)
    v = torch.randn(obj.theta.shape, generator=g, dtype=torch.float64)
    theta = obj.theta.clone().requires_grad_(True)
    (gk,) = torch.autograd.grad(obj.kl(theta), theta, create_graph=True)
    (expected,) = torch.autograd.grad(gk @ v, theta)
    np.testing.assert_allclose(obj.hvp(v).numpy(), expected.numpy(), rtol=1e-7, atol=1e-10)
    eps = 1e-4
    fd = (2 * obj.kl(obj.theta + eps * v) - 2 * obj.kl(obj.theta)) / eps ** 2  # KL(theta)=0
    assert float(v @ obj.hvp(v)) == pytest.approx(float(fd), rel=1e-3)
    assert float(obj.kl(obj.theta)) == pytest.approx(0.0, abs=1e-12)


def test_meta_step_stays_in_the_trust_region_and_improves_the_surrogate():
    learner = MAMLTRPO(_policy(), MAMLSettings(fast_lr=0.3), TRPOSettings(max_kl=0.01))
    support, query = _episodes(1), _episodes(2)
    before = {k: v.clone() for k, v in learner.params.items()}
    obj = learner.objective(learner.batch(support, query), torch.ones(K, dtype=torch.float64))
    result = learner.step(support, query)
    assert result.accepted
    assert result.loss_after < result.loss_before
    # recomputed from scratch at the new parameters
    new_theta = flatten(learner.params)
    assert float(obj.kl(new_theta)) < 0.01
    assert float(obj.loss(new_theta)) == pytest.approx(result.loss_after, rel=1e-9)
    assert not torch.equal(before["w0"], learner.params["w0"])


def test_zero_weight_tasks_take_no_part_in_the_step():
    support, query = _episodes(1), _episodes(2)
    a = MAMLTRPO(_policy(), MAMLSettings(fast_lr=0.3))
    a.step(support, query, weights=[1.0, 0.0, 1.0])
    b = MAMLTRPO(_policy(), MAMLSettings(fast_lr=0.3))
    keep = torch.tensor([0, 2])
    b.step(support.select(keep), query.select(keep))
    for key in a.params:
        torch.testing.assert_close(a.params[key], b.params[key])
    with pytest.raises(InputDataError, match="weights"):
        a.step(support, query, weights=[0.0, 0.0, 0.0])
    with pytest.raises(InputDataError, match="weights"):
        a.step(support, query, weights=[1.0, 1.0])


def test_adapt_is_one_gradient_step():
    params = _policy()
    support = _episodes(1)
    learner = MAMLTRPO(params, MAMLSettings(fast_lr=0.5))
    adapted = learner.adapt(support)
    from pdts.metarl.maml_trpo import support_advantages
    _, adv = support_advantages(support, learner.settings)
    one = adapt(params, support.obs[1], support.actions[1], adv[1], support.mask[1], 0.5)
    torch.testing.assert_close(adapted["w0"][1], one["w0"])
    g = grad(inner_loss)(params, support.obs[1], support.actions[1], adv[1], support.mask[1])
    torch.testing.assert_close(one["w0"], params["w0"] - 0.5 * g["w0"])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_batched_forward_gives_vmaps_numbers_exactly(dtype):
    # the rollouts use it instead of vmap(forward); bit-equality keeps runs as before
    g = torch.Generator().manual_seed(3)
    params = init_policy(10, 2, generator=g, dtype=dtype)
    stacked = {k: v + 0.1 * torch.randn((20,) + v.shape, generator=g, dtype=dtype)
               for k, v in params.items()}
    obs = torch.randn(20, 20, 10, generator=g, dtype=dtype)
    mean, std = batched_forward(stacked, obs)
    ref_mean, ref_std = vmap(forward)(stacked, obs)
    assert torch.equal(mean, ref_mean) and torch.equal(std, ref_std)
    shared_mean, shared_std = forward(params, obs)  # shared parameters need no vmap at all
    ref_mean, ref_std = vmap(forward, in_dims=(None, 0))(params, obs)
    assert torch.equal(shared_mean, ref_mean) and torch.equal(shared_std.expand(20, 2), ref_std)


def test_gradient_and_loss_equal_the_separate_calls_exactly():
    _, _, obj = _objective(weights=torch.tensor([0.2, 1.0, 1.8], dtype=torch.float64))
    gradient, value = obj.gradient_and_loss()
    assert torch.equal(gradient, grad(obj.loss)(obj.theta))  # the plain definition
    assert value == float(obj.loss(obj.theta))
    loss, kl = obj.loss_and_kl(obj.theta)
    assert float(loss) == value and float(kl) == float(obj.kl(obj.theta))
