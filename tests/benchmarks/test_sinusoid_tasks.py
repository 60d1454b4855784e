"""Sinusoid task family: data generation, test protocol, and a short ERM training run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from pdts.benchmarks import sinusoid_tasks as st
from pdts.errors import InputDataError
from pdts.integrations.maml import MAML


def test_space_matches_paper():
    assert st.SINUSOID_SPACE.names == ("amplitude", "phase")
    np.testing.assert_allclose(st.SINUSOID_SPACE.low, [0.1, 0.0])
    np.testing.assert_allclose(st.SINUSOID_SPACE.high, [5.0, math.pi])


def test_sample_batch_shapes_values_and_determinism():
    tasks = st.SINUSOID_SPACE.sample(6, np.random.default_rng(0))
    np_state, torch_state = np.random.get_state()[1].copy(), torch.random.get_rng_state().clone()
    a = st.sample_batch(tasks, 10, 7, torch.Generator().manual_seed(3))
    b = st.sample_batch(tasks, 10, 7, torch.Generator().manual_seed(3))
    c = st.sample_batch(tasks, 10, 7, torch.Generator().manual_seed(4))
    # never the global RNGs
    assert np.array_equal(np.random.get_state()[1], np_state)
    assert torch.equal(torch.random.get_rng_state(), torch_state)

    x_s, y_s, x_q, y_q = a
    assert x_s.shape == y_s.shape == (6, 10, 1) and x_q.shape == y_q.shape == (6, 7, 1)
    assert all(t.dtype == torch.float32 for t in a)
    for u, v in zip(a, b):
        assert torch.equal(u, v)
    assert not torch.allclose(a[0], c[0])
    for x, y in ((x_s, y_s), (x_q, y_q)):
        assert x.min() >= -5.0 and x.max() <= 5.0
        xn = x.double().numpy()[..., 0]
        expect = tasks[:, 0:1] * np.sin(xn + tasks[:, 1:2])
        np.testing.assert_allclose(y.numpy()[..., 0], expect, atol=1e-5)
    # support and query are separate draws, spread over the whole range
    assert not torch.allclose(x_s[:, :7], x_q)
    x_all = st.sample_batch(tasks, 500, 500, torch.Generator().manual_seed(0))[0]
    assert x_all.min() < -4.9 and x_all.max() > 4.9


def test_sample_batch_rejects_bad_tasks():
    with pytest.raises(InputDataError, match=r"\(T, 2\)"):
        st.sample_batch(np.zeros((3, 3)), 10, 10, torch.Generator())
    with pytest.raises(InputDataError, match="k_query"):
        st.sample_batch(np.ones((3, 2)), 10, 0, torch.Generator())


def test_sinusoid_net_architecture():
    net = st.sinusoid_net()
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(1, 40), (40, 40), (40, 1)]
    assert sum(p.numel() for p in net.parameters()) == 1761
    assert sum(isinstance(m, torch.nn.ReLU) for m in net) == 2
    assert net(torch.zeros(5, 1)).shape == (5, 1)


def test_eval_set_and_grid():
    es = st.make_eval_set(20, 10, seed=7)
    again = st.make_eval_set(20, 10, seed=7)
    other = st.make_eval_set(20, 10, seed=8)
    assert len(es) == 20 and es.tasks.shape == (20, 2) and es.x_support.shape == (20, 10, 1)
    assert st.SINUSOID_SPACE.contains(es.tasks).all()
    np.testing.assert_array_equal(es.tasks, again.tasks)
    assert torch.equal(es.x_support, again.x_support)
    assert not np.allclose(es.tasks, other.tasks)
    np.testing.assert_allclose(
        es.y_support.numpy(), st.true_function(es.tasks, es.x_support).numpy()
    )
    x, y = es.grid(1000)
    assert x.shape == (1000, 1) and y.shape == (20, 1000, 1)
    assert x[0, 0] == -5.0 and x[-1, 0] == 5.0
    np.testing.assert_allclose(
        y[3, :, 0].numpy(),
        es.tasks[3, 0] * np.sin(x[:, 0].double().numpy() + es.tasks[3, 1]),
        atol=1e-5,
    )
    assert es.grid(1000)[1] is y  # cached
    fixed = st.make_eval_set(k_support=5, tasks=np.array([[1.0, 0.0], [2.0, 1.0]]))
    assert fixed.x_support.shape == (2, 5, 1)


def test_evaluate_mse_matches_per_task_loop():
    with torch.random.fork_rng(devices=[]):  # seeded init without leaking global RNG state
        torch.manual_seed(0)
        net = st.sinusoid_net()
    maml = MAML(net, inner_lr=0.01)
    es = st.make_eval_set(6, 10, seed=1)
    got = st.evaluate_mse(maml, es, steps=3, lr=0.05, n_points=101)
    assert got.shape == (6,) and got.dtype == np.float64
    x_grid = torch.linspace(-5, 5, 101)[:, None]
    for t in range(6):
        fast = [p.detach().clone().requires_grad_() for p in net.parameters()]

        def f(ws, x):
            h = torch.relu(F.linear(x, ws[0], ws[1]))
            h = torch.relu(F.linear(h, ws[2], ws[3]))
            return F.linear(h, ws[4], ws[5])

        for _ in range(3):
            grads = torch.autograd.grad(F.mse_loss(f(fast, es.x_support[t]), es.y_support[t]), fast)
            fast = [(w - 0.05 * g).detach().requires_grad_() for w, g in zip(fast, grads)]
        a, b = es.tasks[t]
        truth = float(a) * torch.sin(x_grid + float(b))
        expected = F.mse_loss(f(fast, x_grid), truth).item()
        assert got[t] == pytest.approx(expected, rel=1e-5)


def test_erm_training_reduces_test_mse():
    with torch.random.fork_rng(devices=[]):  # seeded init without leaking global RNG state
        torch.manual_seed(0)
        net = st.sinusoid_net()
    maml = MAML(net, inner_lr=0.01, inner_steps=1)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    es = st.make_eval_set(200, 10, seed=123)
    before = st.evaluate_mse(maml, es, steps=10, lr=0.01).mean()
    rng = np.random.default_rng(0)
    gen = torch.Generator().manual_seed(0)
    for _ in range(400):
        tasks = st.SINUSOID_SPACE.sample(16, rng)
        maml.meta_step(opt, *st.sample_batch(tasks, 10, 10, gen))
    after = st.evaluate_mse(maml, es, steps=10, lr=0.01).mean()
    assert after < 0.6 * before, (before, after)
