"""Batched functional MAML against a plain per-task autograd loop."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from torch import nn

from pdts.errors import InputDataError
from pdts.integrations.maml import MAML

T, K, Q, D_IN, D_OUT = 5, 7, 6, 2, 3


def make_net(seed: int = 0) -> nn.Module:
    torch.manual_seed(seed)
    # Tanh rather than ReLU so second-order terms are clearly non-zero.
    return nn.Sequential(nn.Linear(D_IN, 8), nn.Tanh(), nn.Linear(8, 8), nn.Tanh(),
                         nn.Linear(8, D_OUT)).double()


def make_data(seed: int = 1, n_tasks: int = T):
    g = torch.Generator().manual_seed(seed)
    xs = torch.randn(n_tasks, K, D_IN, generator=g, dtype=torch.float64)
    xq = torch.randn(n_tasks, Q, D_IN, generator=g, dtype=torch.float64)
    w = torch.randn(n_tasks, D_IN, D_OUT, generator=g, dtype=torch.float64)
    ys = torch.sin(xs @ w)
    yq = torch.sin(xq @ w)
    return xs, ys, xq, yq


def forward(weights: list[torch.Tensor], x: torch.Tensor) -> torch.Tensor:
    """The same MLP as `make_net`, from an explicit weight list (no torch.func)."""
    w0, b0, w1, b1, w2, b2 = weights
    h = torch.tanh(F.linear(x, w0, b0))
    h = torch.tanh(F.linear(h, w1, b1))
    return F.linear(h, w2, b2)


def reference_step(net, xs, ys, xq, yq, lr, steps, first_order, weights=None):
    """Per-task Python loop with ordinary autograd; returns (losses, grads of the objective)."""
    params = list(net.parameters())
    net.zero_grad()
    losses = []
    for t in range(xs.shape[0]):
        fast = list(params)
        for _ in range(steps):
            inner = F.mse_loss(forward(fast, xs[t]), ys[t])
            grads = torch.autograd.grad(inner, fast, create_graph=not first_order)
            if first_order:
                grads = [g.detach() for g in grads]
            fast = [w - lr * g for w, g in zip(fast, grads)]
        losses.append(F.mse_loss(forward(fast, xq[t]), yq[t]))
    losses = torch.stack(losses)
    w = torch.ones_like(losses) if weights is None else weights
    (w * losses).sum().backward()
    out = [p.grad.clone() for p in params]
    net.zero_grad()
    return losses.detach(), out


def maml_step(net, xs, ys, xq, yq, lr, steps, first_order, weights=None):
    maml = MAML(net, inner_lr=lr, inner_steps=steps, first_order=first_order)
    before = [p.detach().clone() for p in net.parameters()]
    opt = torch.optim.SGD(net.parameters(), lr=0.0)  # grads are inspected, params kept
    losses = maml.meta_step(opt, xs, ys, xq, yq, weights=weights)
    for p, b in zip(net.parameters(), before):
        assert torch.equal(p, b)
    grads = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    return losses, grads


@pytest.mark.parametrize("first_order", [True, False])
@pytest.mark.parametrize("steps", [1, 2])
def test_meta_step_matches_per_task_loop(first_order, steps):
    net = make_net()
    data = make_data()
    ref_losses, ref_grads = reference_step(net, *data, lr=0.3, steps=steps, first_order=first_order)
    losses, grads = maml_step(net, *data, lr=0.3, steps=steps, first_order=first_order)
    assert losses.shape == (T,)
    assert not losses.requires_grad
    torch.testing.assert_close(losses, ref_losses, atol=1e-10, rtol=1e-8)
    for g, r in zip(grads, ref_grads):
        torch.testing.assert_close(g, r, atol=1e-10, rtol=1e-8)


@pytest.mark.parametrize("steps", [1, 2])
def test_second_order_differs_from_first_order(steps):
    # Guards against the second-order mode silently falling back to first order.
    net = make_net()
    data = make_data()
    _, fo = maml_step(net, *data, lr=0.3, steps=steps, first_order=True)
    _, so = maml_step(net, *data, lr=0.3, steps=steps, first_order=False)
    diff = max((a - b).abs().max().item() for a, b in zip(fo, so))
    assert diff > 1e-4


@pytest.mark.parametrize("first_order", [True, False])
def test_query_losses_backward_matches_loop(first_order):
    net = make_net()
    data = make_data()
    ref_losses, ref_grads = reference_step(net, *data, lr=0.2, steps=2, first_order=first_order)
    maml = MAML(net, inner_lr=0.2, inner_steps=2, first_order=first_order)
    losses = maml.query_losses(None, *data)
    assert losses.requires_grad
    losses.sum().backward()
    torch.testing.assert_close(losses.detach(), ref_losses, atol=1e-10, rtol=1e-8)
    for p, r in zip(net.parameters(), ref_grads):
        torch.testing.assert_close(p.grad, r, atol=1e-10, rtol=1e-8)


def test_adapt_matches_loop_and_broadcasts():
    net = make_net()
    xs, ys, _, _ = make_data()
    maml = MAML(net, inner_lr=0.1, inner_steps=3)
    adapted = maml.adapt(None, xs, ys)
    for t in range(T):
        fast = [p.detach().clone().requires_grad_() for p in net.parameters()]
        for _ in range(3):
            grads = torch.autograd.grad(F.mse_loss(forward(fast, xs[t]), ys[t]), fast)
            fast = [(w - 0.1 * g).detach().requires_grad_() for w, g in zip(fast, grads)]
        for name, ref in zip(adapted, fast):
            torch.testing.assert_close(adapted[name][t].detach(), ref.detach())
    zero = maml.adapt(None, xs, ys, steps=0)
    for name, p in net.named_parameters():
        assert zero[name].shape == (T, *p.shape)
        assert torch.equal(zero[name][2], p.detach())


@pytest.mark.parametrize("shared_x", [True, False])
def test_evaluate_matches_loop_and_leaves_model_alone(shared_x):
    net = make_net()
    xs, ys, _, _ = make_data()
    g = torch.Generator().manual_seed(5)
    if shared_x:
        x_eval = torch.linspace(-2, 2, 40, dtype=torch.float64)[:, None].repeat(1, D_IN)
        y_eval = torch.randn(T, 40, D_OUT, generator=g, dtype=torch.float64)
    else:
        x_eval = torch.randn(T, 40, D_IN, generator=g, dtype=torch.float64)
        y_eval = torch.randn(T, 40, D_OUT, generator=g, dtype=torch.float64)
    maml = MAML(net, inner_lr=0.05, inner_steps=1, first_order=False)
    before = [p.detach().clone() for p in net.parameters()]
    results = [maml.evaluate(xs, ys, x_eval, y_eval, steps=4, lr=0.2, chunk_size=c)
               for c in (None, 1, 2, 100)]

    expected = []
    for t in range(T):
        fast = [p.detach().clone().requires_grad_() for p in net.parameters()]
        for _ in range(4):
            grads = torch.autograd.grad(F.mse_loss(forward(fast, xs[t]), ys[t]), fast)
            fast = [(w - 0.2 * g).detach().requires_grad_() for w, g in zip(fast, grads)]
        xe = x_eval if shared_x else x_eval[t]
        expected.append(F.mse_loss(forward(fast, xe), y_eval[t]).detach())
    expected = torch.stack(expected)
    for r in results:
        assert r.shape == (T,) and not r.requires_grad
        torch.testing.assert_close(r, expected, atol=1e-10, rtol=1e-8)
    for p, b in zip(net.parameters(), before):
        assert torch.equal(p, b) and p.grad is None


@pytest.mark.parametrize("first_order", [True, False])
def test_zero_weight_equals_dropping_the_task(first_order):
    net = make_net()
    xs, ys, xq, yq = make_data()
    keep = torch.tensor([0, 2, 3, 4])
    weights = torch.tensor([1.0, 0.0, 1.0, 1.0, 1.0], dtype=torch.float64)
    l_w, g_w = maml_step(net, xs, ys, xq, yq, lr=0.3, steps=1, first_order=first_order,
                         weights=weights)
    l_d, g_d = maml_step(net, xs[keep], ys[keep], xq[keep], yq[keep], lr=0.3, steps=1,
                         first_order=first_order)
    torch.testing.assert_close(l_w[keep], l_d)  # losses are reported unweighted
    for a, b in zip(g_w, g_d):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-10)
    _, g_all = maml_step(net, xs, ys, xq, yq, lr=0.3, steps=1, first_order=first_order)
    assert max((a - b).abs().max().item() for a, b in zip(g_all, g_d)) > 1e-6


def test_general_weights_match_weighted_loop():
    net = make_net()
    data = make_data()
    w = torch.tensor([0.5, 2.0, 0.0, 1.5, 0.25], dtype=torch.float64)
    _, ref = reference_step(net, *data, lr=0.3, steps=1, first_order=True, weights=w)
    _, got = maml_step(net, *data, lr=0.3, steps=1, first_order=True, weights=w.numpy())
    for a, b in zip(got, ref):
        torch.testing.assert_close(a, b, atol=1e-10, rtol=1e-8)


def test_meta_step_updates_parameters_and_reduces_loss():
    net = make_net()
    data = make_data()
    maml = MAML(net, inner_lr=0.1, inner_steps=1)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    first = maml.meta_step(opt, *data).sum()
    for _ in range(50):
        last = maml.meta_step(opt, *data).sum()
    assert last < first


class WithFrozen(nn.Module):
    """A non-Sequential module with a frozen parameter and a buffer."""

    def __init__(self) -> None:
        super().__init__()
        self.lin = nn.Linear(D_IN, D_OUT).double()
        self.scale = nn.Parameter(torch.tensor(2.0, dtype=torch.float64), requires_grad=False)
        self.register_buffer("shift", torch.tensor(0.5, dtype=torch.float64))

    def forward(self, x):
        return self.scale * self.lin(x) + self.shift


def test_frozen_parameters_and_buffers_are_constants():
    torch.manual_seed(0)
    net = WithFrozen()
    xs, ys, xq, yq = make_data()
    maml = MAML(net, inner_lr=0.1)
    assert set(maml.meta_params()) == {"lin.weight", "lin.bias"}
    opt = torch.optim.SGD([p for p in net.parameters() if p.requires_grad], lr=0.0)
    losses = maml.meta_step(opt, xs, ys, xq, yq)
    # per-task loop with the same constants
    w, b = net.lin.weight, net.lin.bias
    net.zero_grad()
    ref = []
    for t in range(T):
        inner = F.mse_loss(2.0 * F.linear(xs[t], w, b) + 0.5, ys[t])
        gw, gb = torch.autograd.grad(inner, (w, b))
        ref.append(F.mse_loss(2.0 * F.linear(xq[t], w - 0.1 * gw, b - 0.1 * gb) + 0.5, yq[t]))
    torch.testing.assert_close(losses, torch.stack(ref).detach())


def test_input_errors():
    net = make_net()
    xs, ys, xq, yq = make_data()
    maml = MAML(net, inner_lr=0.1)
    opt = torch.optim.SGD(net.parameters(), lr=0.0)
    with pytest.raises(InputDataError, match="as many tasks"):
        maml.meta_step(opt, xs, ys, xq[:3], yq[:3])
    with pytest.raises(InputDataError, match="weights"):
        maml.meta_step(opt, xs, ys, xq, yq, weights=torch.ones(3))
    with pytest.raises(InputDataError, match="matching T and K"):
        maml.adapt(None, xs, ys[:, :2])
    with pytest.raises(InputDataError, match="loss"):
        MAML(net, inner_lr=0.1, loss="huber")
    with pytest.raises(InputDataError, match="inner_lr"):
        MAML(net, inner_lr=-1.0)


def test_the_maml_example_runs_every_method_it_is_given():
    """examples/maml_sinusoid_pdts.py on a tiny budget: one table row per method, finite
    numbers, and the same run twice gives the same table (seeded)."""
    import math
    import subprocess
    import sys
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "maml_sinusoid_pdts.py"
    args = [sys.executable, str(example), "--iterations", "3", "--test-tasks", "8",
            "--methods", "erm", "drm", "pdts"]
    outputs = [subprocess.run(args, capture_output=True, text=True, timeout=300, check=False)
               for _ in range(2)]
    assert all(p.returncode == 0 for p in outputs), outputs[0].stderr
    rows = [line.split("|")[1:-1] for line in outputs[0].stdout.splitlines()[2:]]
    assert [r[0].strip() for r in rows] == ["erm", "drm", "pdts"]
    assert all(math.isfinite(float(cell)) for r in rows for cell in r[1:])
    assert outputs[0].stdout == outputs[1].stdout
