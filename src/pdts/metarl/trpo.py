"""TRPO's natural-gradient step on flat parameter vectors (Schulman et al. 2015).

Written here rather than taken from a library: the step must differentiate through MAML's inner
update (a `torch.func` graph), which the maintained TRPO implementations (SB3-contrib, garage)
cannot take as a loss. The constants default to the authors' (pytorch-maml-rl) values.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import torch

Vector = torch.Tensor


@dataclasses.dataclass(frozen=True)
class TRPOSettings:
    """max_kl: trust-region radius; cg_iters, cg_damping: conjugate gradient on `F + damping I`;
    ls_steps, ls_ratio: backtracking line search (step sizes 1, ratio, ratio^2, ...)."""

    max_kl: float = 1e-2
    cg_iters: int = 10
    cg_damping: float = 1e-5
    ls_steps: int = 15
    ls_ratio: float = 0.8


def conjugate_gradient(matvec: Callable[[Vector], Vector], b: Vector, iters: int,
                       tol: float = 1e-10) -> Vector:
    """Approximately solve `A x = b` for symmetric positive definite `A` given as `matvec`."""
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = r @ r
    for _ in range(iters):
        ap = matvec(p)
        alpha = rr / (p @ ap)
        x = x + alpha * p
        r = r - alpha * ap
        rr_new = r @ r
        if rr_new < tol:
            break
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


@dataclasses.dataclass
class TRPOResult:
    """The new parameters and what the step did (`accepted` False: the old ones are kept)."""

    params: Vector
    accepted: bool
    step_size: float
    loss_before: float
    loss_after: float
    kl: float
    backtracks: int


def trpo_step(theta: Vector, loss: Callable[[Vector], Vector] | float,
              loss_and_kl: Callable[[Vector], tuple[Vector, Vector]],
              grad: Vector, hvp: Callable[[Vector], Vector],
              settings: TRPOSettings = TRPOSettings()) -> TRPOResult:
    """One TRPO step from `theta` minimising `loss`.

    Args:
        theta: current parameters (flat).
        loss: the surrogate at `theta` (for `loss_before`), or a function computing it there
            (no gradient needed); pass the value when the gradient's pass already gave it.
        loss_and_kl: the surrogate and the mean KL from the old policy, at a candidate vector.
        grad: gradient of the surrogate at `theta`.
        hvp: Fisher-vector product (the KL's Hessian at `theta`) without damping.
    """
    def damped(v: Vector) -> Vector:
        return hvp(v) + settings.cg_damping * v

    direction = conjugate_gradient(damped, grad, settings.cg_iters)
    shs = 0.5 * (direction @ damped(direction))
    step = direction / torch.sqrt(shs / settings.max_kl)
    before = float(loss(theta)) if callable(loss) else float(loss)
    size = 1.0
    for k in range(settings.ls_steps):
        candidate = theta - size * step
        new_loss, kl = loss_and_kl(candidate)
        if float(new_loss) < before and float(kl) < settings.max_kl:
            return TRPOResult(candidate.detach(), True, size, before, float(new_loss),
                              float(kl), k)
        size *= settings.ls_ratio
    return TRPOResult(theta.detach(), False, 0.0, before, before, 0.0, settings.ls_steps)
