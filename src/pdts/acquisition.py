"""Acquisition functions: score a candidate pool from the risk model's posterior.

Each acquisition maps `n x d` candidates (in the model's input coordinates) to `n` scores, higher
meaning "more worth training on". They differ only in how they use the posterior (joint function draws):

- `UpperConfidenceBound` (MPTS): `gamma0 * mean + gamma1 * std` over `num_samples` joint draws.
- `PosteriorSampling` (PDTS): one joint draw, i.e. Thompson sampling of the whole risk function.
- `PosteriorMean`: the mean over `num_samples` draws (pure exploitation).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import torch

from pdts.errors import InputDataError, check_positive_int
from pdts.risk_models.base import RiskModel


class Acquisition(ABC):
    """Scores candidates; one abstract method."""

    @abstractmethod
    def __call__(
        self, model: RiskModel, candidates: np.ndarray, generator: torch.Generator
    ) -> np.ndarray:
        """`n x d` candidates -> `n` float64 scores."""


@dataclass(frozen=True)
class UpperConfidenceBound(Acquisition):
    """`gamma0 * mean + gamma1 * std` of the predicted risk over `num_samples` joint draws.

    The std is the unbiased sample std across draws (as the authors compute it). Defaults are the
    authors' sinusoid settings; their DR and Meta-RL settings are `num_samples=50, gamma1=5`.
    """

    gamma0: float = 1.0
    gamma1: float = 3.0
    num_samples: int = 20

    def __post_init__(self) -> None:
        check_positive_int(self.num_samples, "num_samples", minimum=2)

    def __call__(self, model, candidates, generator):
        draws = model.sample(candidates, self.num_samples, generator)  # m x n
        mean, std = draws.mean(dim=0), draws.std(dim=0, unbiased=True)
        return (self.gamma0 * mean + self.gamma1 * std).double().numpy()


@dataclass(frozen=True)
class PosteriorSampling(Acquisition):
    """One joint posterior draw: a single `z ~ q(z | H)` shared by every candidate."""

    def __call__(self, model, candidates, generator):
        return model.sample(candidates, 1, generator)[0].double().numpy()


@dataclass(frozen=True)
class PosteriorMean(Acquisition):
    """Mean predicted risk over `num_samples` joint draws."""

    num_samples: int = 20

    def __post_init__(self) -> None:
        if self.num_samples < 1:
            raise InputDataError(f"`num_samples` must be >= 1; got {self.num_samples}")

    def __call__(self, model, candidates, generator):
        return model.sample(candidates, self.num_samples, generator).mean(0).double().numpy()
