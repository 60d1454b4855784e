"""Task spaces: where task identifiers `tau` live and the prior `p(tau)` they are drawn from.

A task space is the first stage of the pipeline: samplers draw candidate pools from it, the risk
model sees tasks in its unit-cube coordinates (`to_unit`), and every task a user hands back to
`sampler.update` is checked against it.

Three spaces ship: `Box` (named continuous identifiers with a uniform prior, used by every paper
benchmark), `FiniteSpace` (a small fixed table of tasks, e.g. levels described by feature rows,
with a uniform prior over rows) and `IndexedSpace` (10^5-10^6 tasks named by integer ids, with an
optional feature matrix; its config holds a fingerprint of the data instead of the data).
"""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pdts.errors import InputDataError, as_float_array, check_positive_int

#: float64 holds every integer below this exactly, so ids beyond it could not round-trip
MAX_ID = 2**53


class TaskSpace(ABC):
    """A set of tasks in `R^d` (`d` identifiers per task) with a prior to draw pools from."""

    names: tuple[str, ...]

    @property
    def dim(self) -> int:
        """Number of identifiers `d` per task (the columns of `sample()` and of `check()`)."""
        return len(self.names)

    @property
    def feature_dim(self) -> int:
        """Columns of `features(tasks)` and `to_unit(tasks)`: the inputs the risk model sees.

        Equal to `dim` unless a task is an id described by a feature row (`IndexedSpace`).
        """
        return self.dim

    @abstractmethod
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw `n` tasks i.i.d. from the prior; returns an `n x d` float64 array."""

    def sample_pool(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """A candidate pool of (up to) `n` tasks for a model-based sampler to score.

        Defaults to `n` i.i.d. prior draws; finite spaces return distinct tasks instead.
        """
        return self.sample(n, rng)

    @abstractmethod
    def contains(self, tasks: np.ndarray) -> np.ndarray:
        """Boolean mask of shape `n`: which rows of the `n x d` array lie in the space."""

    def features(self, tasks: np.ndarray) -> np.ndarray:
        """The raw coordinates that describe `n x d` tasks: `n x feature_dim` float64.

        The identifiers themselves by default (not copied: samplers call this on every candidate
        pool); an `IndexedSpace` maps ids to their feature rows.
        """
        return np.asarray(tasks, dtype=np.float64)

    @abstractmethod
    def to_unit(self, tasks: np.ndarray) -> np.ndarray:
        """Map `n x d` tasks to `n x feature_dim` coordinates in `[0, 1]` (the coordinates the
        risk model and distances use)."""

    @abstractmethod
    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """Inverse of `to_unit` (for finite sets of ids: the nearest task)."""

    @abstractmethod
    def to_config(self) -> dict[str, Any]:
        """A JSON-serialisable description: `space_from_config` rebuilds a `Box` or a
        `FiniteSpace` from it; an `IndexedSpace` records a fingerprint of its data instead."""

    @property
    def fingerprint(self) -> str:
        """`"sha256:<hex>"` identifying this space; equal fingerprints mean the same tasks."""
        canonical = _canonical_json(self.to_config())
        return "sha256:" + hashlib.sha256(canonical.encode()).hexdigest()

    def matches_config(self, config: Any) -> bool:
        """Whether `config` (e.g. `state_dict()["space"]`) describes exactly this space."""
        if not isinstance(config, Mapping):
            return False
        try:
            return _canonical_json(config) == _canonical_json(self.to_config())
        except (TypeError, ValueError):  # arrays, objects: not a config this code wrote
            return False

    def check(self, tasks: Any, name: str = "tasks") -> np.ndarray:
        """Validate user-supplied tasks and return them as an `n x d` float64 array.

        Accepts lists, NumPy arrays and torch tensors of ints or floats. A single task of shape
        `d` (or a scalar in a 1-d space) becomes `1 x d`; an empty list becomes `0 x d`.

        Raises:
            InputDataError: on a wrong shape or dtype, NaN/inf, or rows outside the space.
        """
        array = as_float_array(tasks, name)
        if array.ndim == 0 and self.dim == 1:
            array = array.reshape(1, 1)
        elif array.ndim == 1 and array.shape[0] == 0:
            array = array.reshape(0, self.dim)
        elif array.ndim == 1 and array.shape[0] == self.dim:
            array = array[None, :]
        if array.ndim != 2 or array.shape[1] != self.dim:
            raise InputDataError(
                f"`{name}` must have shape (n, {self.dim}) for this {self.dim}-d space; "
                f"got shape {tuple(array.shape)}"
            )
        inside = self.contains(array)
        if not inside.all():
            first = int(np.flatnonzero(~inside)[0])
            raise InputDataError(
                f"`{name}` must lie in the task space {self!r}; row {first} is "
                f"{array[first].tolist()} ({int((~inside).sum())} row(s) outside)"
            )
        return array


def _canonical_json(config: Mapping[str, Any]) -> str:
    # JSON writes floats with repr, so equal canonical strings mean bit-equal bounds
    return json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _check_names(names: Any, count: int, default_prefix: str = "tau",
                 argument: str = "names") -> tuple[str, ...]:
    """One distinct non-empty string per axis; a lone string names the axis of a 1-d space
    (rather than being split into characters)."""
    if names is None:
        return tuple(f"{default_prefix}{i}" for i in range(count))
    if isinstance(names, str):
        if count != 1:
            raise InputDataError(
                f"`{argument}` must be a sequence of {count} names; got the string {names!r} "
                "(a single string names the only axis of a 1-d space)"
            )
        names = [names]
    if not isinstance(names, Sequence) and not isinstance(names, np.ndarray):
        raise InputDataError(
            f"`{argument}` must be a sequence of {count} strings; got {type(names).__name__}"
        )
    names = tuple(names)
    if not all(isinstance(n, str) and n for n in names):
        raise InputDataError(f"`{argument}` must hold non-empty strings; got {list(names)!r}")
    if len(names) != count:
        raise InputDataError(
            f"`{argument}` must have one entry per dimension ({count}); got {len(names)}"
        )
    if len(set(names)) != len(names):
        raise InputDataError(f"`{argument}` must be unique; got {list(names)}")
    return names


def _check_rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise InputDataError(
            f"`rng` must be a numpy.random.Generator (e.g. np.random.default_rng(0)); got "
            f"{type(rng).__name__}"
        )
    return rng


class Box(TaskSpace):
    """Axis-aligned box `[low, high]` of named continuous identifiers with a uniform prior.

    Args:
        low: lower bounds, length `d`.
        high: upper bounds, length `d`; each must exceed the matching `low`.
        names: one string per identifier (a single string for a 1-d box); defaults to
            `tau0, tau1, ...`.

    >>> space = Box([0.1, 0.0], [5.0, 3.14159], names=["amplitude", "phase"])
    >>> space.sample(3, np.random.default_rng(0)).shape
    (3, 2)
    """

    def __init__(self, low: Any, high: Any, names: Sequence[str] | str | None = None) -> None:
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
        if not np.all(np.isfinite(high_arr - low_arr)):
            raise InputDataError(
                f"`high - low` must be finite in every dimension; got {low_arr.tolist()} to "
                f"{high_arr.tolist()}"
            )
        self.names = _check_names(names, low_arr.size)
        self.low, self.high = low_arr, high_arr
        self.low.setflags(write=False)
        self.high.setflags(write=False)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n = check_positive_int(n, "n")
        return self.low + (self.high - self.low) * _check_rng(rng).random((n, self.dim))

    def contains(self, tasks: np.ndarray) -> np.ndarray:
        return ((tasks >= self.low) & (tasks <= self.high)).all(axis=-1)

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


def _min_max_scaling(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column offset and scale mapping a table's rows onto `[0, 1]`."""
    low = table.min(axis=0)
    span = table.max(axis=0) - low
    return low, np.where(span > 0, span, 1.0)  # a constant column maps to 0


def _row_keys(rows: np.ndarray) -> list[bytes]:
    # -0.0 + 0.0 is +0.0, so rows that compare equal as floats get equal bytes
    rows = np.ascontiguousarray(rows, dtype=np.float64) + 0.0
    return [row.tobytes() for row in rows]


class FiniteSpace(TaskSpace):
    """A fixed table of distinct tasks (rows of features) with a uniform prior over rows.

    `sample` draws rows with replacement (the i.i.d. prior); `sample_pool` returns distinct rows,
    so a model-based sampler's pool holds at most `m` candidates. Membership is a hash lookup of
    each row (O(n d) per check). The whole table is part of `to_config()` and so of every
    sampler's `state_dict()`: for 10^5 tasks or more use `IndexedSpace`.

    Args:
        tasks: an `m x d` array, one distinct row of identifiers per task.
        names: one string per feature column (a single string for one column).
    """

    def __init__(self, tasks: Any, names: Sequence[str] | str | None = None) -> None:
        table = as_float_array(tasks, "tasks", ndim=2)
        if table.shape[0] == 0 or table.shape[1] == 0:
            raise InputDataError(f"`tasks` must be a non-empty 2-d table; got shape {table.shape}")
        self.names = _check_names(names, table.shape[1])
        self._index: dict[bytes, int] = {}
        repeats: list[tuple[int, int]] = []
        for i, key in enumerate(_row_keys(table)):
            first = self._index.setdefault(key, i)
            if first != i:
                repeats.append((i, first))
        if repeats:
            i, first = repeats[0]
            raise InputDataError(
                f"`tasks` must hold distinct rows (a repeated row would be one task counted "
                f"twice); row {i} repeats row {first}: {table[i].tolist()} "
                f"({len(repeats)} repeated row(s))"
            )
        self.table = table
        self.table.setflags(write=False)
        self._low, self._span = _min_max_scaling(table)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n = check_positive_int(n, "n")
        return self.table[_check_rng(rng).integers(0, self.table.shape[0], size=n)].copy()

    def sample_pool(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """`min(n, m)` distinct rows in random order: duplicates would let top-k pick one task
        several times."""
        n = check_positive_int(n, "n")
        rows = _check_rng(rng).permutation(self.table.shape[0])[:n]
        return self.table[rows].copy()

    def contains(self, tasks: np.ndarray) -> np.ndarray:
        keys = _row_keys(np.asarray(tasks, dtype=np.float64).reshape(-1, self.dim))
        return np.fromiter((key in self._index for key in keys), dtype=bool, count=len(keys))

    def to_unit(self, tasks: np.ndarray) -> np.ndarray:
        return (np.asarray(tasks, dtype=np.float64) - self._low) / self._span

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        return self._low + np.asarray(unit, dtype=np.float64) * self._span

    def to_config(self) -> dict[str, Any]:
        return {"type": "finite", "tasks": self.table.tolist(), "names": list(self.names)}

    def __repr__(self) -> str:
        return f"FiniteSpace({self.table.shape[0]} tasks x {self.dim} features)"


class IndexedSpace(TaskSpace):
    """`m` tasks named by integer ids (levels, prompts, seeds...), for `m` up to about 10^6.

    A task is its id: `sample()` returns `n x 1` float64 ids, and `check`/`update` accept `n x 1`
    int or float arrays of ids (float ids must be whole numbers). The prior is uniform over ids;
    `sample_pool` returns distinct ids. An optional `m x f` feature matrix describes the tasks:
    `features(ids)` returns its rows and `to_unit(ids)` the rows min-max scaled to `[0, 1]`, which
    is what the risk model sees and where distances are measured. Without features
    `to_unit` is the id scaled to `[0, 1]`.

    `to_config()` holds a fingerprint (sha256 of the ids' and features' bytes and shapes), not the
    data, so a state dict stays small; `space_from_config` cannot rebuild an `IndexedSpace`.
    Rebuild it from the same data and compare `space.fingerprint` (or call
    `space.matches_config(state["space"])`) to check that a state belongs to it.

    Args:
        ids: the number of tasks `m` (ids `0 .. m-1`) or a 1-d array of `m` distinct integer ids.
        features: optional `m x f` array; row `i` describes `ids[i]`.
        name: name of the id axis.
        feature_names: one string per feature column; defaults to `f0, f1, ...`.

    >>> space = IndexedSpace(1000, features=np.random.default_rng(0).random((1000, 4)))
    >>> space.sample_pool(3, np.random.default_rng(0)).shape, space.feature_dim
    ((3, 1), 4)
    """

    def __init__(self, ids: Any, features: Any = None, *, name: str = "id",
                 feature_names: Sequence[str] | str | None = None) -> None:
        self._ids = _check_ids(ids)
        m = self._ids.size
        self.names = _check_names(name, 1, argument="name")
        self._order = np.argsort(self._ids, kind="stable")
        self._sorted = self._ids[self._order]
        self._contiguous = bool(self._sorted[0] == 0 and self._sorted[-1] == m - 1)
        self._id_low = float(self._sorted[0])
        self._id_span = float(self._sorted[-1] - self._sorted[0]) or 1.0
        self._features: np.ndarray | None = None
        self.feature_names: tuple[str, ...] = ()
        if features is not None:
            table = as_float_array(features, "features", ndim=2)
            if table.shape[0] != m or table.shape[1] == 0:
                raise InputDataError(
                    f"`features` must have shape ({m}, f) with f >= 1, one row per id; got shape "
                    f"{table.shape}"
                )
            table.setflags(write=False)
            self._features = table
            self.feature_names = _check_names(feature_names, table.shape[1], "f",
                                              argument="feature_names")
            self._low, self._span = _min_max_scaling(table)
        elif feature_names is not None:
            raise InputDataError(
                f"`feature_names` must be None when `features` is None; got {feature_names!r}"
            )
        self._ids.setflags(write=False)
        self._fingerprint = self._hash()

    @property
    def size(self) -> int:
        """Number of tasks `m`."""
        return int(self._ids.size)

    @property
    def ids(self) -> np.ndarray:
        """The `m` ids (read-only int64), in the order of the feature rows."""
        return self._ids

    @property
    def feature_dim(self) -> int:
        return 1 if self._features is None else int(self._features.shape[1])

    @property
    def has_features(self) -> bool:
        """Whether ids come with feature rows (without, the only coordinate is the id itself)."""
        return self._features is not None

    def _hash(self) -> str:
        digest = hashlib.sha256(b"pdts.IndexedSpace/1")
        digest.update(repr(self._ids.shape).encode())
        digest.update(self._ids.astype("<i8").tobytes())
        if self._features is None:
            digest.update(b"no features")
        else:
            digest.update(repr(self._features.shape).encode())
            digest.update(np.ascontiguousarray(self._features, dtype="<f8").tobytes())
        return "sha256:" + digest.hexdigest()

    @property
    def fingerprint(self) -> str:
        return self._fingerprint

    def _rows(self, tasks: np.ndarray) -> np.ndarray:
        """Positions in `ids` of the given ids (validated: a stray id would index garbage)."""
        values = self.check(tasks, "tasks")[:, 0].astype(np.int64)
        if self._contiguous:  # the sorted ids are 0 .. m-1, so id v sits at sorted position v
            return self._order[values]
        return self._order[np.searchsorted(self._sorted, values)]

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n = check_positive_int(n, "n")
        rows = _check_rng(rng).integers(0, self.size, size=n)
        return self._ids[rows].astype(np.float64)[:, None]

    def sample_pool(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """`min(n, m)` distinct ids in random order, in O(n) (no permutation of all `m`)."""
        n = check_positive_int(n, "n")
        rows = _check_rng(rng).choice(self.size, size=min(n, self.size), replace=False)
        return self._ids[rows].astype(np.float64)[:, None]

    def contains(self, tasks: np.ndarray) -> np.ndarray:
        tasks = np.asarray(tasks, dtype=np.float64)
        if tasks.ndim != 2 or tasks.shape[1] != 1:
            return np.zeros(tasks.shape[0] if tasks.ndim else 1, dtype=bool)
        values = tasks[:, 0]
        whole = np.isfinite(values) & (np.abs(values) < MAX_ID)
        whole &= values == np.floor(np.where(whole, values, 0.0))
        ints = np.where(whole, values, 0.0).astype(np.int64)
        if self._contiguous:
            return whole & (ints >= 0) & (ints < self.size)
        pos = np.minimum(np.searchsorted(self._sorted, ints), self.size - 1)
        return whole & (self._sorted[pos] == ints)

    def features(self, tasks: np.ndarray) -> np.ndarray:
        """The feature rows of `n x 1` ids (`n x f`), or the ids as floats without features."""
        if self._features is None:
            return self.check(tasks, "tasks").copy()
        return self._features[self._rows(tasks)]

    def to_unit(self, tasks: np.ndarray) -> np.ndarray:
        if self._features is None:
            return (self.check(tasks, "tasks") - self._id_low) / self._id_span
        return (self._features[self._rows(tasks)] - self._low) / self._span

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """The id whose unit coordinates are nearest to each row of `unit` (first on ties)."""
        unit = np.asarray(unit, dtype=np.float64).reshape(-1, self.feature_dim)
        if self._features is None:
            target = self._id_low + unit[:, 0] * self._id_span
            right = np.clip(np.searchsorted(self._sorted, target), 1, self.size - 1)
            left = right - 1
            if self.size == 1:
                return np.full((unit.shape[0], 1), float(self._sorted[0]))
            pick = np.where(target - self._sorted[left] <= self._sorted[right] - target,
                            left, right)
            return self._sorted[pick].astype(np.float64)[:, None]
        table = (self._features - self._low) / self._span
        sq = np.einsum("mf,mf->m", table, table)
        nearest = np.empty(unit.shape[0], dtype=np.int64)
        # chunks keep the n x m distance block near 64 MB for a million tasks
        step = max(1, 2**23 // self.size)
        for start in range(0, unit.shape[0], step):
            part = unit[start:start + step]
            dist = sq[None, :] - 2.0 * part @ table.T
            nearest[start:start + step] = np.argmin(dist, axis=1)
        return self._ids[nearest].astype(np.float64)[:, None]

    def to_config(self) -> dict[str, Any]:
        return {
            "type": "indexed",
            "size": self.size,
            "names": list(self.names),
            "feature_names": list(self.feature_names),
            "fingerprint": self._fingerprint,
        }

    def __repr__(self) -> str:
        features = f", {self.feature_dim} features" if self._features is not None else ""
        return f"IndexedSpace({self.size} tasks{features}, {self._fingerprint[:15]})"


def _check_ids(ids: Any) -> np.ndarray:
    if isinstance(ids, (int, np.integer)) and not isinstance(ids, bool):
        return np.arange(check_positive_int(ids, "ids"), dtype=np.int64)
    values = as_float_array(ids, "ids", ndim=1)
    if values.size == 0:
        raise InputDataError("`ids` must hold at least one id; got an empty array")
    whole = (values == np.floor(values)) & (np.abs(values) < MAX_ID)
    if not np.all(whole):
        i = int(np.flatnonzero(~whole)[0])
        raise InputDataError(
            f"`ids` must be whole numbers with |id| < 2**53; got ids[{i}] = {float(values[i])!r}"
        )
    array = values.astype(np.int64)
    ordered = np.sort(array)
    repeated = np.flatnonzero(ordered[1:] == ordered[:-1])
    if repeated.size:
        raise InputDataError(
            f"`ids` must be distinct; got id {int(ordered[repeated[0]])} more than once "
            f"({repeated.size} repeat(s))"
        )
    return array


def space_from_config(config: dict[str, Any]) -> TaskSpace:
    """Rebuild a `Box` or `FiniteSpace` from `TaskSpace.to_config()` output.

    Raises:
        InputDataError: for an unknown type, or an `IndexedSpace` config (it holds only a
            fingerprint of the data).
    """
    if not isinstance(config, Mapping):
        raise InputDataError(f"`config` must be a dict; got {type(config).__name__}")
    kind = config.get("type")
    try:
        if kind == "box":
            return Box(config["low"], config["high"], config.get("names"))
        if kind == "finite":
            return FiniteSpace(config["tasks"], config.get("names"))
    except KeyError as exc:
        raise InputDataError(f"`config` of type {kind!r} must have key {exc}; got keys "
                             f"{sorted(config)}") from exc
    if kind == "indexed":
        raise InputDataError(
            "`config` describes an IndexedSpace, which cannot be rebuilt from its config alone: "
            "the config holds a fingerprint of the ids/features, not the data. Build "
            "IndexedSpace(ids, features) from the same data, then check "
            f"`space.fingerprint == {config.get('fingerprint')!r}` (or "
            "`space.matches_config(config)`)"
        )
    raise InputDataError(f"`config['type']` must be 'box' or 'finite'; got {kind!r}")
