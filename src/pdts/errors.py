"""Exceptions raised by pdts, and the small argument checks every public entry point shares.

Messages follow one template: "`{argument}` must be {expectation}; got {actual}." so a user can
fix the call without reading our source.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class PDTSError(Exception):
    """Root of every error pdts raises on purpose."""


class InputDataError(PDTSError, ValueError):
    """A value, shape or range that the caller passed is not acceptable."""


class UnknownNameError(PDTSError, KeyError):
    """A registry lookup (sampler, benchmark, setting) with a name that does not exist."""

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0]) if self.args else ""


class MissingDependencyError(PDTSError, ImportError):
    """An optional extra is needed for this feature."""


def as_float_array(value: Any, name: str, *, ndim: int | None = None) -> np.ndarray:
    """Convert lists, NumPy arrays and torch tensors to a float64 NumPy array.

    Raises:
        InputDataError: if `value` is not numeric, has the wrong number of dimensions, or holds
            NaN/inf.
    """
    if hasattr(value, "detach") and hasattr(value, "cpu"):  # torch.Tensor without importing torch
        value = value.detach().cpu().numpy()
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputDataError(f"`{name}` must be numeric; got {type(value).__name__}") from exc
    if ndim is not None and array.ndim != ndim:
        raise InputDataError(
            f"`{name}` must have {ndim} dimension(s); got shape {tuple(array.shape)}"
        )
    if not np.all(np.isfinite(array)):
        bad = int(np.size(array) - np.count_nonzero(np.isfinite(array)))
        raise InputDataError(f"`{name}` must be finite; got {bad} NaN/inf value(s)")
    return array


def check_positive_int(value: Any, name: str, *, minimum: int = 1) -> int:
    """Return `value` as an int, or raise if it is not an integer >= `minimum`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputDataError(f"`{name}` must be an integer >= {minimum}; got {value!r}")
    if value < minimum:
        raise InputDataError(f"`{name}` must be an integer >= {minimum}; got {value}")
    return int(value)


def check_nonnegative(value: Any, name: str) -> float:
    """Return `value` as a float, or raise if it is negative or not finite."""
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise InputDataError(f"`{name}` must be a number >= 0; got {value!r}") from exc
    if not np.isfinite(number) or number < 0:
        raise InputDataError(f"`{name}` must be a finite number >= 0; got {value!r}")
    return number


def check_choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    """Return `value` if it is one of `choices`, else raise naming the allowed values."""
    if value not in choices:
        raise InputDataError(f"`{name}` must be one of {list(choices)}; got {value!r}")
    return value
