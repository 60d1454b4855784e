"""Label statistics shared by the risk models: pooled weighted moments and winsorising."""

from __future__ import annotations

import math

import numpy as np


def winsorise(values: np.ndarray, weights: np.ndarray, clip: float,
              prior: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
    """Clip `values` to `clip` weighted stds around the weighted mean of the clipped values
    (pooled with `prior` (weight, mean, M2) moments of earlier data), iterated to the fixed
    point; returns the clipped values and their (pooled) weighted mean and std.

    One pass is not enough: an absurd risk inflates the std it is clipped with, so among `W`
    values it only shrinks by about `sqrt(W) / clip` per pass. With fewer than about `clip^2`
    values nothing can lie `clip` stds out, and nothing is clipped.
    """
    prior = np.zeros(3) if prior is None else prior
    clipped = values
    for _ in range(100):
        weight, mean, m2 = merge_moments(prior, clipped, weights)
        std = math.sqrt(max(m2, 0.0) / weight)
        low, high = mean - clip * std, mean + clip * std
        if not np.any((clipped < low) | (clipped > high)):
            break
        clipped = np.clip(values, low, high)
    return clipped, mean, std


def merge_moments(moments: np.ndarray, values: np.ndarray, weights: np.ndarray | None = None
                  ) -> np.ndarray:
    """Weighted (weight, mean, M2) after adding `values` (weight 1 each by default; Chan et
    al.'s parallel update)."""
    weight, mean, m2 = moments
    weights = np.ones_like(values) if weights is None else weights
    n = float(np.sum(weights))
    batch_mean = float(np.sum(weights * values) / n)
    batch_m2 = float(np.sum(weights * (values - batch_mean) ** 2))
    total = weight + n
    delta = batch_mean - mean
    m2 = m2 + batch_m2 + delta**2 * weight * n / total
    return np.array([total, mean + delta * n / total, m2])
