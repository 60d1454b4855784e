"""An exact Gaussian process over the most recent evaluations, with pathwise posterior draws.

The GP (squared-exponential ARD kernel, hyperparameters by MAP marginal likelihood) conditions
on the last `window` evaluated tasks; with `half_life > 0` older evaluations count as noisier
(noise variance times `2 ** (age / half_life)`, age in evaluations), because risks drift as the
learner improves. Joint draws use Matheron's rule (Wilson et al., 2020, "Efficiently sampling
functions from Gaussian process posteriors"): a random-feature draw of the prior, corrected by
the exact posterior update on the window, so one draw costs O(n (F + window)) for n candidates.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from pdts.errors import InputDataError, check_nonnegative, check_positive_int
from pdts.risk_models._kernel import (
    FourierFeatures, Hyper, fit_hyper, rbf, recency_weight, standardise,
)
from pdts.risk_models._linalg import cholesky, solve_cholesky, solve_lower
from pdts.risk_models.base import RiskModel, standard_normal
from pdts.seeding import SeedLike, spawn, torch_generator

CHUNK = 32768  # candidates per block: bounds the n x window cross-kernel to ~64 MB


def refit_due(updates: int, every: int) -> bool:
    """Refit at updates 1, 2, 4, ... up to `every`, then every `every` updates."""
    if updates <= every:
        return updates & (updates - 1) == 0
    return updates % every == 0


class GaussianProcess(RiskModel):
    """Exact GP on a window of recent evaluations.

    Args:
        dim: input dimension.
        window: evaluations the posterior conditions on (the most recent ones).
        half_life: recency of the noise inflation, in evaluations (0: all equally reliable).
        num_features: random features of the prior part of each posterior draw.
        refit_every: hyperparameter refits happen at updates 1, 2, 4, ..., then this often.
        fit_steps: Adam steps per refit (warm-started).
        seed: seeds the random-feature basis.
    """

    name = "gp"

    def __init__(self, dim: int, *, window: int = 256, half_life: float = 0.0,
                 num_features: int = 512, refit_every: int = 32, fit_steps: int = 30,
                 seed: SeedLike = None) -> None:
        super().__init__(check_positive_int(dim, "dim"))
        self.window = check_positive_int(window, "window", minimum=2)
        self.half_life = check_nonnegative(half_life, "half_life")
        self.num_features = check_positive_int(num_features, "num_features")
        self.refit_every = check_positive_int(refit_every, "refit_every")
        self.fit_steps = check_positive_int(fit_steps, "fit_steps", minimum=0)
        self.features = FourierFeatures(dim, self.num_features, torch_generator(spawn(seed, 1)[0]))
        self.hyper = Hyper.initial(dim)
        self.x = np.zeros((0, dim))
        self.y = np.zeros(0)
        self.t = np.zeros(0)  # evaluation counter when each point arrived
        self.evaluations = 0
        self._posterior: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def settings(self) -> dict[str, Any]:
        return {"window": self.window, "half_life": self.half_life,
                "num_features": self.num_features, "refit_every": self.refit_every,
                "fit_steps": self.fit_steps}

    # ---------------------------------------------------------------- learning
    def update(self, x, risks, generator):
        self.num_updates += 1
        self.evaluations += len(risks)
        self.x = np.concatenate([self.x, x])[-self.window:]
        self.y = np.concatenate([self.y, risks])[-self.window:]
        self.t = np.concatenate([self.t, np.full(len(risks), self.evaluations, float)])[
            -self.window:]
        self._posterior = None
        ys, scale = self._targets()
        if self.fit_steps and len(ys) >= 2 and refit_due(self.num_updates, self.refit_every):
            self.hyper = fit_hyper(self.x, ys, self.hyper, noise_scale=scale,
                                   steps=self.fit_steps)
        return {"noise": self.hyper.noise, "lengthscale": float(np.min(self.hyper.lengthscale))}

    def _targets(self) -> tuple[np.ndarray, np.ndarray]:
        """Standardised labels and per-point noise inflation of the window."""
        age = self.evaluations - self.t
        scale = 1.0 / recency_weight(age, self.half_life)
        ys, _, _ = standardise(self.y, 1.0 / scale)
        return ys, scale

    def _factor(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Cholesky of K + noise, alpha = K^-1 y, y, noise diagonal), cached until the next update."""
        if self._posterior is None:
            ys, scale = self._targets()
            noise = self.hyper.noise * scale
            chol = cholesky(rbf(self.x, self.x, self.hyper) + np.diag(noise))
            alpha = solve_cholesky(chol, ys)
            self._posterior = (chol, alpha, ys, noise)
        return self._posterior

    # ---------------------------------------------------------------- posterior
    def sample(self, x, num_samples, generator):
        x = np.asarray(x, dtype=np.float64)
        weights = standard_normal((self.num_features, num_samples), generator)
        if len(self.y) == 0:
            return torch.from_numpy(np.ascontiguousarray((self.features(x, self.hyper) @ weights).T))
        chol, _, ys, noise = self._factor()
        eps = standard_normal((len(ys), num_samples), generator) * np.sqrt(noise)[:, None]
        prior_at_data = self.features(self.x, self.hyper) @ weights
        correction = solve_cholesky(chol, ys[:, None] - prior_at_data - eps)  # window x m
        out = np.empty((num_samples, len(x)))
        for start in range(0, len(x), CHUNK):
            part = x[start:start + CHUNK]
            out[:, start:start + CHUNK] = (self.features(part, self.hyper) @ weights
                                           + rbf(part, self.x, self.hyper) @ correction).T
        return torch.from_numpy(out)

    def predict(self, x, generator=None, num_samples=20):
        x = np.asarray(x, dtype=np.float64)
        if len(self.y) == 0:
            return np.zeros(len(x)), np.full(len(x), np.sqrt(self.hyper.outputscale))
        chol, alpha, _, _ = self._factor()
        mean, var = np.empty(len(x)), np.empty(len(x))
        for start in range(0, len(x), CHUNK):
            cross = rbf(x[start:start + CHUNK], self.x, self.hyper)
            mean[start:start + CHUNK] = cross @ alpha
            half = solve_lower(chol, cross.T)  # window x chunk
            var[start:start + CHUNK] = self.hyper.outputscale - (half * half).sum(0)
        return mean, np.sqrt(np.maximum(var, 0.0))

    # ---------------------------------------------------------------- state
    def state_dict(self):
        return {"model": self.name, "settings": self.settings(), "dim": self.dim,
                "num_updates": self.num_updates, "evaluations": self.evaluations,
                "hyper": self.hyper.as_list(), "features": self.features.state(),
                "x": self.x.copy(), "y": self.y.copy(), "t": self.t.copy()}

    def load_state_dict(self, state):
        self._check_state(state, ("dim", "num_updates", "evaluations", "hyper", "features", "x",
                                  "y", "t"))
        x, y, t = (np.asarray(state[k], dtype=np.float64) for k in ("x", "y", "t"))
        if state["dim"] != self.dim or x.ndim != 2 or x.shape[1] != self.dim or not (
                len(x) == len(y) == len(t)) or len(state["hyper"]) != self.dim + 2:
            raise InputDataError(f"`state` must come from a {self.dim}-d GP with matching "
                                 "window arrays")
        self.num_updates, self.evaluations = int(state["num_updates"]), int(state["evaluations"])
        self.hyper = Hyper.from_list(list(state["hyper"]))
        self.features.load(state["features"])
        self.x, self.y, self.t = x, y, t
        self._posterior = None
