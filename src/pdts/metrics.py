"""Risk metrics for held-out task sets: CVaR and Pearson correlation of predicted vs true risk.

CVaR_alpha (paper Sec. 2.1, the DRM objective: the mean over the worst ``(1 - alpha)`` fraction
of tasks), with the authors' evaluation convention: sort the per-task values from worst to best
and average the first ``max(1, floor(N * (1 - alpha)))``. So with 1000 test tasks CVaR_0.9 is the
mean of the worst 100; floor (not ceil) means a tail that does not fill a whole task is dropped, and at
least one task is always kept. CVaR_alpha -> the worst value as alpha -> 1, and alpha -> 0 gives the
mean (``alpha = 0`` is exactly the mean).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pdts.errors import InputDataError, as_float_array, check_real


def tail_size(n: int, alpha: float) -> int:
    """Number of worst values averaged by `cvar` for `n` values."""
    return max(1, math.floor(n * (1.0 - alpha) + 1e-9))


def cvar(values: Any, alpha: float, *, returns: bool = False) -> float:
    """Mean of the worst `(1 - alpha)` fraction of `values`.

    Args:
        values: per-task losses (higher is worse), or returns if `returns=True` (lower is worse).
        alpha: confidence level in [0, 1) (a Python or NumPy number); CVaR_0.9 averages the
            worst 10%, CVaR_0 is the mean.
        returns: treat `values` as returns, so the worst values are the lowest.

    >>> cvar([1.0, 2.0, 3.0, 4.0], 0.5)
    3.5
    >>> cvar([1.0, 2.0, 3.0, 4.0], 0.5, returns=True)
    1.5
    """
    array = as_float_array(values, "values", ndim=1)
    if array.size == 0:
        raise InputDataError("`values` must hold at least one value; got an empty array")
    if isinstance(alpha, np.floating) and alpha.dtype.itemsize < 8:
        # float32(0.6) is 0.6000000238: the floor in `tail_size` would drop a whole task, so
        # take the decimal the user typed (NumPy prints the shortest round-tripping one)
        alpha = float(str(alpha))
    alpha = check_real(alpha, "alpha", low=0.0, high=1.0, high_open=True)
    ordered = np.sort(array)  # ascending
    m = tail_size(array.size, alpha)
    tail = ordered[:m] if returns else ordered[-m:]
    return float(tail.mean())


def pearson(predicted: Any, actual: Any) -> float:
    """Pearson correlation of predicted vs realised risk; NaN if either side is constant."""
    x = as_float_array(predicted, "predicted", ndim=1)
    y = as_float_array(actual, "actual", ndim=1)
    if x.shape != y.shape:
        raise InputDataError(
            f"`actual` must have the same length as `predicted` ({x.size}); got {y.size}"
        )
    if x.size < 2:
        raise InputDataError(f"`predicted` must hold at least 2 values; got {x.size}")
    x, y = x - x.mean(), y - y.mean()
    denom = math.sqrt(float((x * x).sum()) * float((y * y).sum()))
    return float((x * y).sum() / denom) if denom > 0 else float("nan")
