"""MAML on sinusoid regression with pdts choosing the tasks: a complete single-file run.

A task is a sinusoid `y = a sin(x - b)` with amplitude `a` in [0.1, 5] and phase `b` in [0, pi]
(the paper's benchmark). Each iteration the sampler proposes B tasks; first-order MAML adapts to
each from K support points, the per-task query losses are the risks fed back to the sampler, and
their weighted sum is the meta-loss. After training, every method is scored on the same held-out
tasks: the test MSE after 10 adaptation steps, its mean and CVaR_alpha (the mean of the worst
1 - alpha), lower is better. Each method trains from the same seed.

    python examples/maml_sinusoid_pdts.py                       # ERM and PDTS, about 30 s of one core
    python examples/maml_sinusoid_pdts.py --iterations 5000 --methods erm drm mpts pdts

The benchmark behind docs/results/sinusoid.md is `pdts run sinusoid` (the same model, with
evaluation schedules, checkpoints and reports).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

import pdts
from pdts.integrations.maml import MAML

SPACE = pdts.Box(low=[0.1, 0.0], high=[5.0, math.pi], names=["amplitude", "phase"])


def sinusoid_data(tasks: np.ndarray, points: int, gen: torch.Generator):
    """`T x points x 1` inputs in [-5, 5] and targets `a sin(x - b)` for each task `(a, b)`."""
    x = torch.rand(len(tasks), points, 1, generator=gen) * 10.0 - 5.0
    a, b = (torch.as_tensor(tasks[:, i], dtype=torch.float32)[:, None, None] for i in (0, 1))
    return x, a * torch.sin(x - b)


def train(method: str, args: argparse.Namespace) -> MAML:
    torch.manual_seed(args.seed)  # the network's initial weights
    net = torch.nn.Sequential(torch.nn.Linear(1, 40), torch.nn.ReLU(), torch.nn.Linear(40, 40),
                              torch.nn.ReLU(), torch.nn.Linear(40, 1))
    maml = MAML(net, inner_lr=0.001, inner_steps=1, first_order=True)
    optimizer = torch.optim.Adam(net.parameters(), lr=0.001)
    sampler = pdts.make_sampler(method, SPACE, batch_size=args.batch_size, seed=args.seed)
    data_gen = torch.Generator().manual_seed(args.seed)
    for _ in range(args.iterations):
        tasks = sampler.sample()  # DRM asks for 2B tasks and keeps the worst B
        x_s, y_s = sinusoid_data(tasks, args.shots, data_gen)
        x_q, y_q = sinusoid_data(tasks, args.shots, data_gen)
        optimizer.zero_grad()
        losses = maml.query_losses(None, x_s, y_s, x_q, y_q)  # T per-task query MSEs
        weights = sampler.update(tasks, losses.detach().double().numpy())
        (torch.as_tensor(weights, dtype=losses.dtype) * losses).sum().backward()
        optimizer.step()
    return maml


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--methods", nargs="+", default=["erm", "pdts"],
                        choices=pdts.available_samplers())
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--shots", type=int, default=10, help="support (and query) points")
    parser.add_argument("--test-tasks", type=int, default=500)
    parser.add_argument("--alpha", type=float, default=0.9)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for name in ("iterations", "batch_size", "shots", "test_tasks"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1; got {getattr(args, name)}")
    if not 0 <= args.alpha < 1:
        parser.error(f"--alpha must be in [0, 1); got {args.alpha}")
    torch.set_num_threads(1)

    # the held-out tasks and their data: one draw, the same for every method
    test_tasks = SPACE.sample(args.test_tasks, np.random.default_rng(12345))
    test_gen = torch.Generator().manual_seed(12345)
    x_s, y_s = sinusoid_data(test_tasks, args.shots, test_gen)
    x_e, y_e = sinusoid_data(test_tasks, 200, test_gen)
    print(f"| method | mean test MSE | CVaR_{args.alpha:g} |\n|---|---|---|")
    for method in args.methods:
        mse = train(method, args).evaluate(x_s, y_s, x_e, y_e, steps=10).numpy()
        print(f"| {method} | {mse.mean():.3f} | {pdts.cvar(mse, args.alpha):.3f} |")


if __name__ == "__main__":
    main()
