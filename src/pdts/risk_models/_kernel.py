"""The squared-exponential ARD kernel shared by the GP and random-feature models.

Hyperparameters (lengthscales per input, output scale, noise) are the MAP of the exact marginal
likelihood on standardised labels under weak log-normal priors (inputs live in the unit cube, so
one set of priors suits every task space). A hand-written fit rather than gpytorch/botorch:
those refit through LBFGS with heavy per-call overhead (tens of ms), and these models refit
inside the user's training loop on a few hundred points; warm-started Adam on a handful of
log-parameters with the closed-form gradient is all that needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy.linalg import cho_factor, cho_solve

from pdts.risk_models._linalg import inverse_from_cholesky, solve_cholesky, try_cholesky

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


def _prior(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Centres and spreads of the log-parameters' priors: `dim` lengthscales, scale, noise."""
    centre = np.array([_PRIOR["lengthscale"][0]] * dim + [_PRIOR["outputscale"][0],
                                                          _PRIOR["noise"][0]])
    spread = np.array([_PRIOR["lengthscale"][1]] * dim + [_PRIOR["outputscale"][1],
                                                          _PRIOR["noise"][1]])
    return centre, spread


def squared_differences(x: np.ndarray) -> np.ndarray:
    """`d x n^2`: row k holds `(x_ik - x_jk)^2` for every pair `(i, j)`, row-major."""
    n, d = x.shape
    cols = np.ascontiguousarray(x.T)
    return ((cols[:, :, None] - cols[:, None, :]) ** 2).reshape(d, n * n)


def _objective_grad(theta: np.ndarray, diff2: np.ndarray, y: np.ndarray, scale: np.ndarray,
                    base: np.ndarray, prior: tuple[np.ndarray, np.ndarray]
                    ) -> np.ndarray | None:
    """Gradient of `neg_log_posterior` in the log-parameters `theta`, or None where the kernel
    matrix is not positive definite.

    `d nll / d theta = tr((K^-1 - alpha alpha^T) dK/dtheta) / 2`. `diff2` holds the squared
    differences one `n^2` row per input, so the kernel's exponent and each lengthscale's trace
    are one matrix-vector product each, and `K^-1` comes from `potri`: 1.5-2.2x faster than an
    `n x n x d` array reduced over its short last axis and an inverse by two triangular solves
    (docs/benchmarks.md, fourteenth session); the two round differently, by about 1e-15 of the
    fitted values. `diff2` is `squared_differences(x)`, `base` an `n x n` buffer and `prior`
    `_prior(d)`, all made once per refit.
    """
    d, n = len(theta) - 2, len(y)
    ls, outputscale, noise = np.exp(theta[:d]), math.exp(theta[d]), math.exp(theta[d + 1])
    np.dot(-0.5 / ls**2, diff2, out=base.reshape(n * n))
    np.exp(base, out=base)
    base *= outputscale
    k = base.copy()
    k[np.diag_indices(n)] += noise * scale + MIN_NOISE
    chol = try_cholesky(k)
    if chol is None:
        return None
    alpha = solve_cholesky(chol, y)
    w = inverse_from_cholesky(chol)
    w -= np.outer(alpha, alpha)
    wb = w * base
    grad = np.empty_like(theta)
    grad[:d] = (0.5 / ls**2) * (diff2 @ wb.reshape(n * n))  # dK/dlog ls_k = K * diff2_k / ls_k^2
    grad[d] = 0.5 * wb.sum()
    grad[d + 1] = 0.5 * float(np.diag(w) @ (noise * scale))
    centre, spread = prior
    return grad / n + (theta - centre) / spread**2 / n


def fit_hyper(x: np.ndarray, y: np.ndarray, start: Hyper, *, noise_scale: np.ndarray | None = None,
              steps: int = 30, lr: float = 0.1) -> Hyper:
    """MAP hyperparameters for standardised `y` at `x`, warm-started from `start`.

    `noise_scale` (per point, >= 1) inflates the noise of older points (recency weighting).
    Adam on log-parameters with the closed-form gradient (`_objective_grad`; NumPy/SciPy:
    torch's CPU Cholesky and its backward are ~30x slower at this size).
    """
    n, d = x.shape
    scale = np.ones(n) if noise_scale is None else np.asarray(noise_scale, dtype=np.float64)
    theta = np.array([*np.log(start.lengthscale), math.log(start.outputscale),
                      math.log(max(start.noise, MIN_NOISE))])
    diff2, prior = squared_differences(x), _prior(d)
    low = np.array([math.log(0.01)] * d + [math.log(1e-3)] * 2)
    high = np.array([math.log(10.0)] * d + [math.log(1e2)] * 2)
    m1, m2 = np.zeros_like(theta), np.zeros_like(theta)
    base = np.empty((n, n))
    for step in range(1, steps + 1):
        grad = _objective_grad(theta, diff2, y, scale, base, prior)
        if grad is None:
            break
        m1 = 0.9 * m1 + 0.1 * grad
        m2 = 0.999 * m2 + 0.001 * grad * grad
        theta = theta - lr * (m1 / (1 - 0.9**step)) / (np.sqrt(m2 / (1 - 0.999**step)) + 1e-8)
        theta = np.clip(theta, low, high)
    values = np.exp(theta)
    return Hyper(values[:d].copy(), float(values[d]), float(values[d + 1]) + MIN_NOISE)


def neg_log_posterior(x: np.ndarray, y: np.ndarray, hyper: Hyper,
                      noise_scale: np.ndarray | None = None) -> float:
    """The objective `fit_hyper` minimises (per point), for tests and diagnostics."""
    n, d = x.shape
    scale = np.ones(n) if noise_scale is None else np.asarray(noise_scale, dtype=np.float64)
    k = rbf(x, x, hyper)
    k[np.diag_indices(n)] += (hyper.noise - MIN_NOISE) * scale + MIN_NOISE
    factor = cho_factor(k, lower=True, check_finite=False)
    nll = 0.5 * y @ cho_solve(factor, y) + np.log(np.diag(factor[0])).sum()
    theta = np.array([*np.log(hyper.lengthscale), math.log(hyper.outputscale),
                      math.log(hyper.noise - MIN_NOISE)])
    centre, spread = _prior(d)
    return float((nll + 0.5 * (((theta - centre) / spread) ** 2).sum()) / n)


_ROWS = 4096  # candidates per block in `FourierFeatures.evaluate`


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

    def evaluate(self, x: np.ndarray, hyper: Hyper, weights: np.ndarray) -> np.ndarray:
        """`phi(x) @ weights` (`n x m`), in float32 torch chunks: scoring 10^6 candidates is
        dominated by the `n x F` cosines, which torch vectorises and threads."""
        omega = torch.from_numpy(self.omega / hyper.lengthscale[:, None]).float()
        phase = torch.from_numpy(self.phase).float()
        w = torch.from_numpy(weights * math.sqrt(2.0 * hyper.outputscale / self.num_features))
        w = w.float()
        xt = torch.from_numpy(np.ascontiguousarray(x))
        if len(x) <= _ROWS:  # a sampler's pool: one block, no output buffer to fill
            return (torch.addmm(phase, xt.float(), omega).cos_() @ w).double().numpy()
        out = torch.empty(len(x), weights.shape[1], dtype=torch.float64)
        # 4096-row blocks keep the `block x F` array in cache between the product, the cosine
        # and the second product (2.3x faster than 65536-row blocks for 10^6 x 128 here)
        for start in range(0, len(x), _ROWS):
            part = xt[start:start + _ROWS].float()
            proj = torch.addmm(phase, part, omega).cos_()
            out[start:start + _ROWS] = (proj @ w).double()
        return out.numpy()

    def state(self) -> list[np.ndarray]:
        return [self.omega.copy(), self.phase.copy()]

    def load(self, state: list[np.ndarray]) -> None:
        self.omega, self.phase = np.array(state[0]), np.array(state[1])


def recency_weight(age: np.ndarray | float, half_life: float) -> np.ndarray | float:
    """`0.5 ** (age / half_life)`: an evaluation's weight after `age` evaluations (1 if 0)."""
    return 0.5 ** (np.asarray(age, dtype=np.float64) / half_life) if half_life > 0 else (
        np.ones_like(np.asarray(age, dtype=np.float64)))


def standardise(y: np.ndarray, weights: np.ndarray | None = None, clip: float = 5.0
                ) -> tuple[np.ndarray, float, float]:
    """Weighted z-scores clipped to `[-clip, clip]`, with the mean and std used."""
    w = np.ones_like(y) if weights is None else weights
    mean = float(np.average(y, weights=w))
    std = float(np.sqrt(np.average((y - mean) ** 2, weights=w)))
    std = std if std > 1e-12 * max(1.0, abs(mean)) else 1.0
    return np.clip((y - mean) / std, -clip, clip), mean, std
