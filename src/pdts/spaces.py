"""Task spaces: where task identifiers `tau` live and the prior `p(tau)` they are drawn from.

A task space is the first stage of the pipeline: samplers draw candidate pools from it, the risk
model sees identifiers in its unit-cube coordinates, and every task a user hands back to
`sampler.update` is checked against it.

Two spaces ship: `Box` (named continuous identifiers with a uniform prior, used by every paper
benchmark) and `FiniteSpace` (a fixed table of tasks, e.g. levels or prompts described by feature
rows, with a uniform prior over rows).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from pdts.errors import InputDataError, as_float_array, check_positive_int


class TaskSpace(ABC):
    """A set of task identifiers in `R^d` with a prior to sample candidate pools from."""

    names: tuple[str, ...]

    @property
    def dim(self) -> int:
        """Number of identifiers `d` per task."""
        return len(self.names)

    @abstractmethod
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw `n` tasks i.i.d. from the prior; returns an `n x d` float64 array."""

    def sample_pool(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """A candidate pool of (up to) `n` tasks for a model-based sampler to score.

        Defaults to `n` i.i.d. prior draws; finite spaces return distinct rows instead.
        """
        return self.sample(n, rng)

    @abstractmethod
    def contains(self, tasks: np.ndarray) -> np.ndarray:
        """Boolean mask of shape `n`: which rows of the `n x d` array lie in the space."""

    @abstractmethod
    def to_unit(self, tasks: np.ndarray) -> np.ndarray:
        """Map `n x d` tasks to `[0, 1]^d` (the coordinates the risk model and distances use)."""

    @abstractmethod
    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """Inverse of `to_unit`."""

    @abstractmethod
    def to_config(self) -> dict[str, Any]:
        """A JSON-serialisable description from which `space_from_config` rebuilds the space."""

    def check(self, tasks: Any, name: str = "tasks") -> np.ndarray:
        """Validate user-supplied tasks and return them as an `n x d` float64 array.

        Accepts lists, NumPy arrays and torch tensors; a single task of shape `d` becomes `1 x d`.

        Raises:
            InputDataError: on a wrong shape, NaN/inf, or rows outside the space.
        """
        array = as_float_array(tasks, name)
        if array.ndim == 1 and array.shape[0] == self.dim:
            array = array[None, :]
        if array.ndim != 2 or array.shape[1] != self.dim:
            raise InputDataError(
                f"`{name}` must have shape (n, {self.dim}) for this {self.dim}-d space; "
                f"got shape {tuple(array.shape)}"
            )
        inside = self.contains(array)
        if not np.all(inside):
            first = int(np.flatnonzero(~inside)[0])
            raise InputDataError(
                f"`{name}` must lie in the task space {self!r}; row {first} is "
                f"{array[first].tolist()} ({int((~inside).sum())} row(s) outside)"
            )
        return array


class Box(TaskSpace):
    """Axis-aligned box `[low, high]` of named continuous identifiers with a uniform prior.

    Args:
        low: lower bounds, length `d`.
        high: upper bounds, length `d`; each must exceed the matching `low`.
        names: one name per identifier; defaults to `tau0, tau1, ...`.

    >>> space = Box([0.1, 0.0], [5.0, 3.14159], names=["amplitude", "phase"])
    >>> space.sample(3, np.random.default_rng(0)).shape
    (3, 2)
    """

    def __init__(self, low: Any, high: Any, names: Sequence[str] | None = None) -> None:
        low_arr = np.atleast_1d(as_float_array(low, "low"))
        high_arr = np.atleast_1d(as_float_array(high, "high"))
        if low_arr.ndim != 1 or low_arr.size == 0:
            raise InputDataError(
                f"`low` must be a non-empty 1-d sequence; got shape {low_arr.shape}"
            )
        if high_arr.shape != low_arr.shape:
            raise InputDataError(
                f"`high` must have the same shape as `low` {low_arr.shape}; got {high_arr.shape}"
            )
        bad = np.flatnonzero(low_arr >= high_arr)
        if bad.size:
            i = int(bad[0])
            raise InputDataError(
                f"`low` must be < `high` in every dimension; got low[{i}]={low_arr[i]} >= "
                f"high[{i}]={high_arr[i]}"
            )
        if names is None:
            names = [f"tau{i}" for i in range(low_arr.size)]
        names = tuple(str(n) for n in names)
        if len(names) != low_arr.size:
            raise InputDataError(
                f"`names` must have one entry per dimension ({low_arr.size}); got {len(names)}"
            )
        if len(set(names)) != len(names):
            raise InputDataError(f"`names` must be unique; got {list(names)}")
        self.low, self.high, self.names = low_arr, high_arr, names
        self.low.setflags(write=False)
        self.high.setflags(write=False)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n = check_positive_int(n, "n")
        return self.low + (self.high - self.low) * rng.random((n, self.dim))

    def contains(self, tasks: np.ndarray) -> np.ndarray:
        return np.all((tasks >= self.low) & (tasks <= self.high), axis=-1)

    def to_unit(self, tasks: np.ndarray) -> np.ndarray:
        return (np.asarray(tasks, dtype=np.float64) - self.low) / (self.high - self.low)

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        return self.low + np.asarray(unit, dtype=np.float64) * (self.high - self.low)

    def to_config(self) -> dict[str, Any]:
        return {
            "type": "box",
            "low": self.low.tolist(),
            "high": self.high.tolist(),
            "names": list(self.names),
        }

    def __repr__(self) -> str:
        bounds = ", ".join(
            f"{n}=[{lo:g}, {hi:g}]" for n, lo, hi in zip(self.names, self.low, self.high)
        )
        return f"Box({bounds})"


class FiniteSpace(TaskSpace):
    """A fixed table of tasks (rows of features) with a uniform prior over rows.

    `sample` draws rows with replacement (the i.i.d. prior); `sample_pool` returns distinct rows,
    so a model-based sampler's pool holds at most `m` candidates.

    Args:
        tasks: an `m x d` array, one row of identifiers per task.
        names: one name per feature column.
    """

    def __init__(self, tasks: Any, names: Sequence[str] | None = None) -> None:
        table = as_float_array(tasks, "tasks", ndim=2)
        if table.shape[0] == 0 or table.shape[1] == 0:
            raise InputDataError(f"`tasks` must be a non-empty 2-d table; got shape {table.shape}")
        self.table = table
        self.table.setflags(write=False)
        if names is None:
            names = [f"tau{i}" for i in range(table.shape[1])]
        self.names = tuple(str(n) for n in names)
        if len(self.names) != table.shape[1]:
            raise InputDataError(
                f"`names` must have one entry per column ({table.shape[1]}); got {len(self.names)}"
            )
        self._low = table.min(axis=0)
        span = table.max(axis=0) - self._low
        self._span = np.where(span > 0, span, 1.0)  # a constant column maps to 0

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n = check_positive_int(n, "n")
        return self.table[rng.integers(0, self.table.shape[0], size=n)].copy()

    def sample_pool(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """`min(n, m)` distinct rows in random order: duplicates would let top-k pick one task
        several times."""
        n = check_positive_int(n, "n")
        rows = rng.permutation(self.table.shape[0])[:n]
        return self.table[rows].copy()

    def contains(self, tasks: np.ndarray) -> np.ndarray:
        # a row belongs if it equals some row of the table (exact match on features)
        eq = np.all(tasks[:, None, :] == self.table[None, :, :], axis=-1)
        return np.any(eq, axis=1)

    def to_unit(self, tasks: np.ndarray) -> np.ndarray:
        return (np.asarray(tasks, dtype=np.float64) - self._low) / self._span

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        return self._low + np.asarray(unit, dtype=np.float64) * self._span

    def to_config(self) -> dict[str, Any]:
        return {"type": "finite", "tasks": self.table.tolist(), "names": list(self.names)}

    def __repr__(self) -> str:
        return f"FiniteSpace({self.table.shape[0]} tasks x {self.dim} features)"


def space_from_config(config: dict[str, Any]) -> TaskSpace:
    """Rebuild a space from `TaskSpace.to_config()` output."""
    kind = config.get("type")
    if kind == "box":
        return Box(config["low"], config["high"], config.get("names"))
    if kind == "finite":
        return FiniteSpace(config["tasks"], config.get("names"))
    raise InputDataError(f"`config['type']` must be 'box' or 'finite'; got {kind!r}")
