"""Sinusoid regression task family (Finn et al. 2017), as used by the MPTS/PDTS sinusoid benchmark.

A task `tau = (a, b)` is the curve `y = a * sin(x + b)` with amplitude `a` in `[0.1, 5]`, phase
`b` in `[0, pi]` and inputs `x ~ U[-5, 5]`. (The authors' code uses `sin(x + b)`; the paper
writes `sin(x - b)`.) The learner is the 1-40-40-1 ReLU MLP; the test protocol adapts on each
test task's fixed 10-point support set with 10 SGD steps at lr 0.001 and reports the MSE against
the true curve on a 1000-point linspace over `[-5, 5]`.

All randomness comes from the `torch.Generator` (or seed) the caller passes; the global NumPy and
torch RNGs are never touched.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor, nn

from pdts.errors import InputDataError, check_positive_int
from pdts.spaces import Box

if TYPE_CHECKING:  # keep the import graph one-way at runtime
    from pdts.integrations.maml import MAML

__all__ = [
    "SINUSOID_SPACE",
    "X_RANGE",
    "EvalSet",
    "eval_grid",
    "evaluate_mse",
    "make_eval_set",
    "sample_batch",
    "sinusoid_net",
    "true_function",
]

SINUSOID_SPACE = Box([0.1, 0.0], [5.0, math.pi], names=["amplitude", "phase"])
X_RANGE = (-5.0, 5.0)
TEST_SEED = 1_000_000  # the authors fix their 1000 test tasks with this seed


def _check_tasks(tasks: np.ndarray) -> np.ndarray:
    # Hot path (every meta-iteration): a shape check only, not the full `space.check`.
    arr = np.asarray(tasks, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputDataError(
            f"`tasks` must have shape (T, 2) (amplitude, phase); got {tuple(arr.shape)}"
        )
    return arr


def true_function(tasks: np.ndarray, x: Tensor) -> Tensor:
    """`a * sin(x + b)` for every task.

    Args:
        tasks: `T x 2` array of (amplitude, phase).
        x: `T x K x 1` inputs, or `K x 1` inputs shared by all tasks.

    Returns:
        `T x K x 1` targets with the dtype and device of `x`.
    """
    arr = _check_tasks(tasks)
    ab = torch.as_tensor(arr, dtype=x.dtype, device=x.device)
    a, b = ab[:, 0, None, None], ab[:, 1, None, None]
    return a * torch.sin(x + b)


def sample_batch(
    tasks: np.ndarray,
    k_support: int,
    k_query: int,
    generator: torch.Generator,
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Draw independent support and query sets for each task.

    Args:
        tasks: `T x 2` array of (amplitude, phase).
        k_support: support points per task `K`.
        k_query: query points per task `Q`.
        generator: the only source of randomness.

    Returns:
        `(x_s, y_s, x_q, y_q)`: float32 tensors of shapes `T x K x 1`, `T x K x 1`, `T x Q x 1`,
        `T x Q x 1`, with `x ~ U[-5, 5]`.
    """
    arr = _check_tasks(tasks)
    k_support = check_positive_int(k_support, "k_support")
    k_query = check_positive_int(k_query, "k_query")
    n = arr.shape[0]
    lo, hi = X_RANGE
    # One draw for support and query together: fewer generator calls; the two sets are still
    # independent because every coordinate is an independent uniform.
    x = lo + (hi - lo) * torch.rand(n, k_support + k_query, 1, generator=generator)
    y = true_function(arr, x)
    return x[:, :k_support], y[:, :k_support], x[:, k_support:], y[:, k_support:]


def sinusoid_net(hidden: Sequence[int] = (40, 40)) -> nn.Module:
    """The `1 -> 40 -> 40 -> 1` ReLU MLP of the benchmark (PyTorch default initialisation)."""
    layers: list[nn.Module] = []
    width = 1
    for h in hidden:
        h = check_positive_int(h, "hidden")
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, 1))
    return nn.Sequential(*layers)


def eval_grid(tasks: np.ndarray, n_points: int = 1000) -> tuple[Tensor, Tensor]:
    """The test grid: `n_points` evenly spaced inputs over `[-5, 5]` and each task's true curve.

    Returns:
        `(x, y)` float32: `x` is `N x 1` (shared by all tasks), `y` is `T x N x 1`.
    """
    n_points = check_positive_int(n_points, "n_points")
    x = torch.linspace(*X_RANGE, n_points).unsqueeze(-1)
    return x, true_function(tasks, x)


@dataclass
class EvalSet:
    """A fixed set of test tasks with fixed support sets.

    Attributes:
        tasks: `n x 2` float64 array of (amplitude, phase).
        x_support: `n x K x 1` float32 support inputs.
        y_support: `n x K x 1` float32 support targets.
    """

    tasks: np.ndarray
    x_support: Tensor
    y_support: Tensor
    _grids: dict[int, tuple[Tensor, Tensor]] = field(
        default_factory=dict, repr=False, compare=False
    )

    def __len__(self) -> int:
        return int(self.tasks.shape[0])

    def grid(self, n_points: int = 1000) -> tuple[Tensor, Tensor]:
        """`eval_grid(self.tasks, n_points)`, cached: it is reused at every evaluation."""
        if n_points not in self._grids:
            self._grids[n_points] = eval_grid(self.tasks, n_points)
        return self._grids[n_points]


def make_eval_set(
    n_tasks: int = 1000,
    k_support: int = 10,
    *,
    seed: int = TEST_SEED,
    generator: torch.Generator | None = None,
    tasks: np.ndarray | None = None,
) -> EvalSet:
    """Build a fixed test (or validation) set: tasks from the uniform prior and their supports.

    Args:
        n_tasks: number of tasks (ignored when `tasks` is given).
        k_support: support points per task.
        seed: seeds a fresh generator when `generator` is None. The default matches the seed the
            authors use for their test set (the draws themselves differ: they use NumPy's global
            RNG).
        generator: source of randomness; overrides `seed`.
        tasks: explicit `n x 2` tasks (e.g. an out-of-distribution grid) instead of prior draws;
            only the support points are then random.
    """
    if generator is None:
        generator = torch.Generator().manual_seed(int(seed))
    if tasks is None:
        n_tasks = check_positive_int(n_tasks, "n_tasks")
        unit = torch.rand(n_tasks, SINUSOID_SPACE.dim, generator=generator, dtype=torch.float64)
        task_arr = SINUSOID_SPACE.from_unit(unit.numpy())
    else:
        task_arr = _check_tasks(tasks).copy()
    k_support = check_positive_int(k_support, "k_support")
    lo, hi = X_RANGE
    x = lo + (hi - lo) * torch.rand(task_arr.shape[0], k_support, 1, generator=generator)
    return EvalSet(task_arr, x, true_function(task_arr, x))


def evaluate_mse(
    maml: MAML,
    eval_set: EvalSet,
    steps: int = 10,
    lr: float = 0.001,
    n_points: int = 1000,
    chunk_size: int | None = None,
) -> np.ndarray:
    """Per-task test MSE after adapting on each task's support set (the authors' protocol).

    Args:
        maml: the learner; its model is not modified.
        eval_set: the fixed tasks and supports.
        steps: inner SGD steps at test time (authors: 10).
        lr: inner step size at test time (authors: 0.001).
        n_points: size of the linspace over `[-5, 5]` the MSE is measured on (authors: 1000).
        chunk_size: tasks per vmapped chunk of the grid forward pass (bounds memory at
            `chunk x n_points x 40` floats; None picks a cache-friendly size, 25 for 1000 points).

    Returns:
        An `n` float64 array of per-task MSEs.
    """
    x_grid, y_grid = eval_set.grid(n_points)
    losses = maml.evaluate(
        eval_set.x_support,
        eval_set.y_support,
        x_grid,
        y_grid,
        steps=steps,
        lr=lr,
        chunk_size=chunk_size,
    )
    return losses.double().numpy()
