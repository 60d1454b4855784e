"""Bayesian linear regression on random Fourier features, with exponential forgetting.

`f(x) = phi(x) . w`, `w ~ N(0, I)`, where `phi` are random Fourier features of a squared-
exponential ARD kernel (Rahimi and Recht, 2007), so the model is a finite-basis approximation of
a GP. Every evaluation's weight halves each `half_life` evaluations, because risks drift as the
learner improves; the weighted sufficient statistics make an update O(n F^2) and a joint
posterior draw over N candidates one `N x F` product, so PDTS can score 10^6 candidates. Kernel
hyperparameters are refitted by marginal likelihood on the most recent evaluations
(`pdts.risk_models._kernel.fit_hyper`) at updates 1, 2, 4, ... and then every `refit_every`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from pdts.errors import InputDataError, check_nonnegative, check_positive_int
from pdts.risk_models._kernel import (
    FourierFeatures, Hyper, fit_hyper, recency_weight, standardise,
)
from pdts.risk_models._linalg import cholesky, solve_cholesky, solve_lower
from pdts.risk_models.base import RiskModel, standard_normal
from pdts.risk_models.gp import refit_due
from pdts.seeding import SeedLike, spawn, torch_generator

CLIP = 5.0  # standardised labels beyond this many stds are winsorised
BATCH_CACHE_ROWS = 4096  # larger batches' features are not kept for reuse


class RandomFeatureModel(RiskModel):
    """Random-feature Bayesian linear regression with forgetting.

    Args:
        dim: input dimension.
        num_features: size `F` of the random basis.
        half_life: evaluations after which an observation's weight has halved (0: never).
        window: recent evaluations kept to rebuild the statistics after a refit.
        fit_points: most recent evaluations the hyperparameters are fitted on.
        refit_every: refits at updates 1, 2, 4, ..., then this often.
        fit_steps: Adam steps per refit (0 keeps the initial hyperparameters).
        seed: seeds the random basis.
    """

    name = "random_features"

    # Speed defaults (docs/benchmarks.md): 128 features and refits on the latest 128 points
    # every 256 updates cost the sinusoid run a fraction of what 256 / 256 / 32 did; on the
    # landscape suite they score within noise of those (docs/results/landscapes.md). 64 features
    # in two dimensions cost a fifth less per sinusoid step but gave up 1.3 points of the
    # suite's gain and one bad sinusoid seed in three (docs/benchmarks.md).
    def __init__(self, dim: int, *, num_features: int = 128, half_life: float = 256.0,
                 window: int = 1024, fit_points: int = 128, refit_every: int = 256,
                 fit_steps: int = 30, seed: SeedLike = None) -> None:
        super().__init__(check_positive_int(dim, "dim"))
        self.num_features = check_positive_int(num_features, "num_features")
        self.half_life = check_nonnegative(half_life, "half_life")
        self.window = check_positive_int(window, "window", minimum=2)
        self.fit_points = check_positive_int(fit_points, "fit_points", minimum=2)
        self.refit_every = check_positive_int(refit_every, "refit_every")
        self.fit_steps = check_positive_int(fit_steps, "fit_steps", minimum=0)
        self.features = FourierFeatures(dim, self.num_features, torch_generator(spawn(seed, 1)[0]))
        self.hyper = Hyper.initial(dim)
        self.x, self.y, self.t = np.zeros((0, dim)), np.zeros(0), np.zeros(0)
        self.evaluations = 0
        self._reset_stats()
        self._posterior: tuple[np.ndarray, np.ndarray] | None = None
        self._batch_phi: tuple[np.ndarray, Hyper, np.ndarray] | None = None

    def settings(self) -> dict[str, Any]:
        return {"num_features": self.num_features, "half_life": self.half_life,
                "window": self.window, "fit_points": self.fit_points,
                "refit_every": self.refit_every, "fit_steps": self.fit_steps}

    def _reset_stats(self) -> None:
        f = self.num_features
        # weighted sums: phi phi^T, phi, phi * y, 1, y, y^2 (labels raw, so standardising later
        # with the current mean and std stays exact)
        self.s_pp, self.s_p, self.s_py = np.zeros((f, f)), np.zeros(f), np.zeros(f)
        self.s_1 = self.s_y = self.s_yy = 0.0

    def _phi(self, x: np.ndarray) -> np.ndarray:
        """`features(x)`, reusing the last batch's: a sampler predicts a batch's risks (the
        Pearson diagnostic) and then updates on the same batch, and the float64 cosines of the
        features are a third of an update."""
        if len(x) > BATCH_CACHE_ROWS:  # copying and comparing would cost what it saves
            return self.features(x, self.hyper)
        cached = self._batch_phi
        if cached is not None and cached[1] is self.hyper and cached[0].shape == x.shape and (
                np.array_equal(cached[0], x)):
            return cached[2]
        phi = self.features(x, self.hyper)
        self._batch_phi = (x.copy(), self.hyper, phi)
        return phi

    def _add(self, x: np.ndarray, y: np.ndarray, w: np.ndarray) -> None:
        phi = self._phi(x)
        self.s_pp += (phi * w[:, None]).T @ phi
        self.s_p += w @ phi
        self.s_py += (w * y) @ phi
        self.s_1 += float(w.sum())
        self.s_y += float(w @ y)
        self.s_yy += float(w @ (y * y))

    # ---------------------------------------------------------------- learning
    def update(self, x, risks, generator):
        self.num_updates += 1
        risks = np.asarray(risks, dtype=np.float64)
        if self.s_1 > 1.0:  # winsorise against the running scale before anything is stored
            mean, std = self._scale()
            risks = np.clip(risks, mean - CLIP * std, mean + CLIP * std)
        n = len(risks)
        self.evaluations += n
        self.x = np.concatenate([self.x, x])[-self.window:]
        self.y = np.concatenate([self.y, risks])[-self.window:]
        self.t = np.concatenate([self.t, np.full(n, self.evaluations, float)])[-self.window:]
        self._posterior = None
        if self.fit_steps and len(self.y) >= 2 and refit_due(self.num_updates, self.refit_every):
            recent = slice(-self.fit_points, None)
            age = self.evaluations - self.t[recent]
            weight = recency_weight(age, self.half_life)
            ys, _, _ = standardise(self.y[recent], weight, CLIP)
            scale = 1.0 / weight
            self.hyper = fit_hyper(self.x[recent], ys, self.hyper, noise_scale=scale,
                                   steps=self.fit_steps)
            self._reset_stats()  # the basis changed: rebuild the statistics from the window
            self._add(self.x, self.y, recency_weight(self.evaluations - self.t, self.half_life))
        else:
            decay = float(recency_weight(n, self.half_life))
            for name in ("s_pp", "s_p", "s_py"):
                getattr(self, name).__imul__(decay)
            self.s_1, self.s_y, self.s_yy = (decay * self.s_1, decay * self.s_y,
                                             decay * self.s_yy)
            self._add(x, risks, np.ones(n))
        return {"noise": self.hyper.noise, "lengthscale": float(np.min(self.hyper.lengthscale))}

    def _scale(self) -> tuple[float, float]:
        mean = self.s_y / self.s_1
        var = self.s_yy / self.s_1 - mean * mean
        std = float(np.sqrt(var)) if var > 1e-24 * max(1.0, mean * mean) else 1.0
        return float(mean), std

    def _factor(self) -> tuple[np.ndarray, np.ndarray]:
        """(Cholesky of the weight precision, posterior mean weights) in standardised units."""
        if self._posterior is None:
            mean, std = self._scale()
            b = (self.s_py - mean * self.s_p) / std
            noise = self.hyper.noise
            precision = self.s_pp / noise
            precision[np.diag_indices(self.num_features)] += 1.0  # I + s_pp / noise
            chol = cholesky(precision)
            w_mean = solve_cholesky(chol, b / noise)
            self._posterior = (chol, w_mean)
        return self._posterior

    # ---------------------------------------------------------------- posterior
    def _weights(self, num_samples: int, generator: torch.Generator) -> np.ndarray:
        eps = standard_normal((self.num_features, num_samples), generator)
        if self.s_1 == 0.0:
            return eps
        chol, w_mean = self._factor()
        # w = mean + L^-T eps has covariance (L L^T)^-1
        draw = solve_lower(chol, eps, trans=1)
        return w_mean[:, None] + draw

    def sample(self, x, num_samples, generator):
        x = np.asarray(x, dtype=np.float64)
        weights = self._weights(num_samples, generator)
        return torch.from_numpy(np.ascontiguousarray(
            self.features.evaluate(x, self.hyper, weights).T))

    def predict(self, x, generator=None, num_samples=20):
        x = np.asarray(x, dtype=np.float64)
        phi = self.features(x, self.hyper)
        if self.s_1 == 0.0:
            return np.zeros(len(x)), np.sqrt((phi * phi).sum(1))
        chol, w_mean = self._factor()
        half = solve_lower(chol, phi.T)
        return phi @ w_mean, np.sqrt((half * half).sum(0))

    def predict_mean(self, x, generator=None):
        x = np.asarray(x, dtype=np.float64)
        if self.s_1 == 0.0:
            return np.zeros(len(x))
        phi = self._phi(x)
        return phi @ self._factor()[1]  # no triangular solve for std

    # ---------------------------------------------------------------- state
    _ARRAYS = ("x", "y", "t", "s_pp", "s_p", "s_py")

    def state_dict(self):
        state = {"model": self.name, "settings": self.settings(), "dim": self.dim,
                 "num_updates": self.num_updates, "evaluations": self.evaluations,
                 "hyper": self.hyper.as_list(), "features": self.features.state(),
                 "sums": [self.s_1, self.s_y, self.s_yy]}
        state.update({k: getattr(self, k).copy() for k in self._ARRAYS})
        return state

    def load_state_dict(self, state):
        self._check_state(state, ("dim", "num_updates", "evaluations", "hyper", "features",
                                  "sums", *self._ARRAYS))
        f, d = self.num_features, self.dim
        arrays = {k: np.asarray(state[k], dtype=np.float64) for k in self._ARRAYS}
        shapes_ok = (state["dim"] == d and arrays["x"].ndim == 2 and arrays["x"].shape[1] == d
                     and len(arrays["x"]) == len(arrays["y"]) == len(arrays["t"])
                     and arrays["s_pp"].shape == (f, f) and arrays["s_p"].shape == (f,)
                     and arrays["s_py"].shape == (f,) and len(state["hyper"]) == d + 2
                     and len(state["sums"]) == 3)
        if not shapes_ok:
            raise InputDataError(f"`state` must come from a {d}-d random_features model with "
                                 f"{f} features")
        self.num_updates, self.evaluations = int(state["num_updates"]), int(state["evaluations"])
        self.hyper = Hyper.from_list(list(state["hyper"]))
        self.features.load(state["features"])
        self.s_1, self.s_y, self.s_yy = (float(v) for v in state["sums"])
        for k, v in arrays.items():
            setattr(self, k, v)
        self._posterior, self._batch_phi = None, None
