"""The squared-exponential ARD kernel shared by the GP and random-feature models.

Hyperparameters (lengthscales per input, output scale, noise) are the MAP of the exact marginal
likelihood on standardised labels under weak log-normal priors (inputs live in the unit cube, so
one set of priors suits every task space). A hand-written fit rather than gpytorch/botorch:
those refit through LBFGS with heavy per-call overhead (tens of ms), and these models refit
inside the user's training loop on a few hundred points; warm-started Adam on a
64-parameter-at-most problem is all that needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

# priors (log scale): lengthscale ~ LN(log 0.3, 1); noise var ~ LN(log 0.05, 2);
# output scale ~ LN(0, 1). Wide enough that the data decide, firm enough for 10 points.
_PRIOR = {"lengthscale": (math.log(0.3), 1.0), "noise": (math.log(0.05), 2.0),
          "outputscale": (0.0, 1.0)}
MIN_NOISE = 1e-4


@dataclass
class Hyper:
    """Kernel hyperparameters on the standardised label scale."""

    lengthscale: np.ndarray  # d
    outputscale: float
    noise: float

    @classmethod
    def initial(cls, dim: int) -> Hyper:
        return cls(np.full(dim, 0.3), 1.0, 0.05)

    def as_list(self) -> list[float]:
        return [*self.lengthscale.tolist(), self.outputscale, self.noise]

    @classmethod
    def from_list(cls, values: list[float]) -> Hyper:
        return cls(np.asarray(values[:-2], dtype=np.float64), float(values[-2]),
                   float(values[-1]))


def rbf(a: np.ndarray, b: np.ndarray, hyper: Hyper) -> np.ndarray:
    """`n x m` kernel matrix between the rows of `a` and `b`."""
    a, b = a / hyper.lengthscale, b / hyper.lengthscale
    sq = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return hyper.outputscale * np.exp(-0.5 * np.maximum(sq, 0.0))


def fit_hyper(x: np.ndarray, y: np.ndarray, start: Hyper, *, noise_scale: np.ndarray | None = None,
              steps: int = 30, lr: float = 0.1) -> Hyper:
    """MAP hyperparameters for standardised `y` at `x`, warm-started from `start`.

    `noise_scale` (per point, >= 1) inflates the noise of older points (recency weighting).
    """
    xt = torch.as_tensor(x, dtype=torch.float64)
    yt = torch.as_tensor(y, dtype=torch.float64)
    scale = torch.ones(len(y), dtype=torch.float64) if noise_scale is None else (
        torch.as_tensor(noise_scale, dtype=torch.float64))
    params = torch.tensor([*np.log(start.lengthscale), math.log(start.outputscale),
                           math.log(max(start.noise, MIN_NOISE))], dtype=torch.float64,
                          requires_grad=True)
    # Adam by hand: torch.optim's first use imports torch._dynamo (seconds per process)
    moment1, moment2 = torch.zeros_like(params), torch.zeros_like(params)
    n, d = xt.shape
    eye = torch.eye(n, dtype=torch.float64)
    for step in range(1, steps + 1):
        log_ls, log_os, log_noise = params[:d], params[d], params[d + 1]
        z = xt / log_ls.exp()
        sq = torch.cdist(z, z).pow(2)
        noise = log_noise.exp() + MIN_NOISE
        k = log_os.exp() * torch.exp(-0.5 * sq) + torch.diag(noise * scale) + 1e-8 * eye
        chol, info = torch.linalg.cholesky_ex(k)
        if int(info) != 0:
            break
        alpha = torch.cholesky_solve(yt[:, None], chol)[:, 0]
        nll = 0.5 * yt @ alpha + chol.diagonal().log().sum()
        prior = sum(((p - mu) / sd) ** 2 for p, (mu, sd) in [
            *((v, _PRIOR["lengthscale"]) for v in log_ls),
            (log_os, _PRIOR["outputscale"]), (log_noise, _PRIOR["noise"])])
        loss = (nll + 0.5 * prior) / n
        (grad,) = torch.autograd.grad(loss, params)
        with torch.no_grad():
            moment1.mul_(0.9).add_(grad, alpha=0.1)
            moment2.mul_(0.999).addcmul_(grad, grad, value=0.001)
            denom = (moment2 / (1 - 0.999**step)).sqrt_().add_(1e-8)
            params.sub_(lr * moment1 / (1 - 0.9**step) / denom)
            # keep lengthscales in a range the unit cube can resolve
            params[:d].clamp_(math.log(0.01), math.log(10.0))
            params[d:].clamp_(math.log(1e-3), math.log(1e2))
    values = params.detach().exp().numpy()
    return Hyper(values[:d].copy(), float(values[d]), float(values[d + 1]) + MIN_NOISE)


class FourierFeatures:
    """Random Fourier features of the RBF kernel: `k(a, b) ~ phi(a) . phi(b)`.

    The frequencies are drawn once (standard normal, divided by the lengthscales at use), so
    changing hyperparameters keeps the same random basis.
    """

    def __init__(self, dim: int, num_features: int, generator: torch.Generator) -> None:
        self.omega = torch.randn(dim, num_features, generator=generator,
                                 dtype=torch.float64).numpy()
        self.phase = (2 * math.pi) * torch.rand(num_features, generator=generator,
                                                dtype=torch.float64).numpy()
        self.num_features = num_features

    def __call__(self, x: np.ndarray, hyper: Hyper) -> np.ndarray:
        """`n x F` features (float64)."""
        proj = (x / hyper.lengthscale) @ self.omega
        proj += self.phase
        np.cos(proj, out=proj)
        proj *= math.sqrt(2.0 * hyper.outputscale / self.num_features)
        return proj

    def state(self) -> list[np.ndarray]:
        return [self.omega.copy(), self.phase.copy()]

    def load(self, state: list[np.ndarray]) -> None:
        self.omega, self.phase = np.array(state[0]), np.array(state[1])


def standardise(y: np.ndarray, weights: np.ndarray | None = None, clip: float = 5.0
                ) -> tuple[np.ndarray, float, float]:
    """Weighted z-scores clipped to `[-clip, clip]`, with the mean and std used."""
    w = np.ones_like(y) if weights is None else weights
    mean = float(np.average(y, weights=w))
    std = float(np.sqrt(np.average((y - mean) ** 2, weights=w)))
    std = std if std > 1e-12 * max(1.0, abs(mean)) else 1.0
    return np.clip((y - mean) / std, -clip, clip), mean, std
