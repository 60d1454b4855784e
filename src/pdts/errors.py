"""Exceptions raised by pdts, and the small argument checks every public entry point shares.

Messages follow one template: "`{argument}` must be {expectation}; got {actual}." so a user can
fix the call without reading our source.
"""

from __future__ import annotations

import math
import numbers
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
    """Convert lists, NumPy arrays and torch tensors of integers or floats to a float64 array.

    Booleans, complex numbers, strings and objects are rejected rather than coerced: `True` as a
    risk or `"0.5"` as a coordinate is far more often a bug than an intent.

    Raises:
        InputDataError: if `value` is not numeric, has the wrong number of dimensions, or holds
            NaN/inf.
    """
    if type(value) is np.ndarray and value.dtype == np.float64 and (
            ndim is None or value.ndim == ndim) and np.isfinite(value).all():
        return value  # the common case, every sampler step: nothing to convert or report
    if hasattr(value, "detach") and hasattr(value, "cpu"):  # torch.Tensor without importing torch
        tensor = value.detach().cpu()
        # bfloat16 and friends have no NumPy dtype; float64 holds them exactly
        value = tensor.double().numpy() if tensor.dtype.is_floating_point else tensor.numpy()
    try:
        raw = value if isinstance(value, np.ndarray) else np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nested lists
        raise InputDataError(
            f"`{name}` must be numeric: a rectangular array of numbers; got "
            f"{type(value).__name__} ({exc})"
        ) from exc
    if raw.dtype.kind not in "iuf":
        raise InputDataError(
            f"`{name}` must be numeric (integers or floats); got {type(value).__name__} of dtype "
            f"{raw.dtype}"
        )
    array = np.asarray(raw, dtype=np.float64)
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


def check_real(
    value: Any, name: str, *, low: float = -np.inf, high: float = np.inf,
    low_open: bool = False, high_open: bool = False,
) -> float:
    """Return `value` as a float if it is a finite real number (Python or NumPy, not bool) in the
    interval from `low` to `high` (closed unless `low_open` / `high_open`)."""
    if not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Real):
        number = float(value)
        if math.isfinite(number) and (low < number if low_open else low <= number) and (
                number < high if high_open else number <= high):
            return number
    # the message is built only on failure: samplers check their settings every step
    expectation = "a finite number"
    if math.isfinite(low) and math.isfinite(high):
        left, right = "(" if low_open else "[", ")" if high_open else "]"
        expectation += f" in {left}{low:g}, {high:g}{right}"
    elif math.isfinite(low):
        expectation += f" {'>' if low_open else '>='} {low:g}"
    elif math.isfinite(high):
        expectation += f" {'<' if high_open else '<='} {high:g}"
    raise InputDataError(f"`{name}` must be {expectation}; got {value!r}")


def check_nonnegative(value: Any, name: str) -> float:
    """Return `value` as a float, or raise if it is negative, not finite or not a number."""
    return check_real(value, name, low=0.0)


def check_choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    """Return `value` if it is one of `choices`, else raise naming the allowed values."""
    if value not in choices:
        raise InputDataError(f"`{name}` must be one of {list(choices)}; got {value!r}")
    return value
