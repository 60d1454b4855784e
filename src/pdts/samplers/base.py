"""The one interface every task sampler implements.

A sampler runs inside the user's training loop::

    tasks = sampler.sample()                  # (n, d) tasks to evaluate, in the space's units
    risks = evaluate(tasks)                   # higher = harder, e.g. query loss or -return
    weights = sampler.update(tasks, risks)    # (n,) per-task training weights
    train_on(tasks, risks, weights)

`update` accepts any batch of tasks inside the space, not only the last `sample()`: a partial
batch when some episodes are still running, or tasks evaluated elsewhere. Each subclass documents
what it does with such a batch. An empty batch (`0 x d` tasks, 0 risks) is a no-op.

Checkpoints: `state_dict()` / `load_state_dict()`. Loading validates the whole state first
(`_validate_state`, which subclasses extend) and only then restores it, so a rejected state leaves
the sampler exactly as it was.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from pdts.errors import InputDataError, as_float_array, check_positive_int
from pdts.seeding import SeedLike, numpy_rng, spawn
from pdts.spaces import TaskSpace

#: `update` rejects risks with `|risk| >= MAX_ABS_RISK`. Risk models train in float32, whose
#: squares overflow beyond about 1.8e19; 1e12 leaves room for squared errors summed over a batch of
#: a million tasks, and is far beyond any loss or negated return a training loop produces.
MAX_ABS_RISK = 1e12


class TaskSampler(ABC):
    """Proposes tasks to train on and turns their realised risks into training weights.

    Args:
        space: the task space `p(tau)` is defined on.
        batch_size: `B`, the number of tasks the learner trains on per iteration.
        seed: root seed; every random stream of the sampler is spawned from it.

    Attributes:
        num_evaluations: tasks handed out by `sample()` so far (the evaluation cost).
        num_updates: calls to `update()` with a non-empty batch so far.
        stats: diagnostics of the last `update()` (e.g. the risk model's Pearson correlation).
    """

    name: ClassVar[str]
    #: whether `update` can return weights other than all ones (DRM, GDRM); integrations use it
    #: to decide whether weights must reach the learner
    returns_weights: ClassVar[bool] = False
    #: whether the sampler trains a risk model on the batches it is given (MPTS, PDTS, ...)
    trains_risk_model: ClassVar[bool] = False

    def __init__(self, space: TaskSpace, batch_size: int, *, seed: SeedLike = None) -> None:
        if not isinstance(space, TaskSpace):
            raise InputDataError(
                f"`space` must be a pdts TaskSpace (e.g. pdts.Box); got {type(space).__name__}"
            )
        self.space = space
        self.batch_size = check_positive_int(batch_size, "batch_size")
        self._streams = spawn(seed, 4)
        self._rng = numpy_rng(self._streams[0])
        self._num_evaluations = 0
        self._num_updates = 0
        self.stats: dict[str, float] = {}

    @property
    def num_evaluations(self) -> int:
        """Tasks handed out by `sample()` so far (the evaluation cost)."""
        return self._num_evaluations

    @num_evaluations.setter
    def num_evaluations(self, value: int) -> None:
        self._num_evaluations = check_positive_int(value, "num_evaluations", minimum=0)

    @property
    def num_updates(self) -> int:
        """Calls to `update()` with a non-empty batch so far."""
        return self._num_updates

    @num_updates.setter
    def num_updates(self, value: int) -> None:
        self._num_updates = check_positive_int(value, "num_updates", minimum=0)

    @property
    def evaluations_per_sample(self) -> int:
        """How many tasks one `sample()` asks the caller to evaluate."""
        return self.batch_size

    def sample(self) -> np.ndarray:
        """The tasks to evaluate this iteration: `evaluations_per_sample x d`, float64."""
        tasks = self._propose()
        self._num_evaluations += tasks.shape[0]
        return tasks

    def update(self, tasks: Any, risks: Any) -> np.ndarray:
        """Feed back realised risks (higher = harder); returns `n` per-task training weights.

        `tasks` is any `n x d` batch inside the space, `risks` the `n` finite risks, each with
        `|risk| < MAX_ABS_RISK` (1e12). An empty batch (`n = 0`) returns an empty weight array
        and changes nothing: it is not counted in `num_updates` and the sampler learns nothing.

        Raises:
            InputDataError: on tasks outside the space or of the wrong shape, on NaN/inf or
                absurdly large risks, or on a risk count that differs from the task count. A
                rejected batch leaves the sampler unchanged.
        """
        tasks = self.space.check(tasks, "tasks")
        risks = as_float_array(risks, "risks")
        if risks.ndim == 0 and tasks.shape[0] == 1:
            risks = risks.reshape(1)
        if risks.ndim != 1 or risks.shape[0] != tasks.shape[0]:
            raise InputDataError(
                f"`risks` must have shape ({tasks.shape[0]},), one per task; got shape "
                f"{tuple(risks.shape)}"
            )
        too_large = np.abs(risks) >= MAX_ABS_RISK
        if too_large.any():
            i = int(np.flatnonzero(too_large)[0])
            raise InputDataError(
                f"`risks` must satisfy |risk| < {MAX_ABS_RISK:g} (rescale the risk); got "
                f"risks[{i}] = {float(risks[i])!r} ({int(too_large.sum())} value(s) too large)"
            )
        if tasks.shape[0] == 0:
            return np.zeros(0)
        weights = self._observe(tasks, risks)
        self._num_updates += 1
        return weights

    @abstractmethod
    def _propose(self) -> np.ndarray:
        """Draw the next tasks."""

    @abstractmethod
    def _observe(self, tasks: np.ndarray, risks: np.ndarray) -> np.ndarray:
        """Learn from validated, non-empty `n x d` tasks and `n` risks; return `n` weights."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly where this sampler stands."""
        return {
            "sampler": self.name,
            "space": self.space.to_config(),
            "batch_size": self.batch_size,
            "rng": self._rng.bit_generator.state,
            "num_evaluations": self._num_evaluations,
            "num_updates": self._num_updates,
            "stats": dict(self.stats),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a `state_dict()` taken from a sampler built with the same settings.

        The whole state is validated before anything changes (`_validate_state`).

        Raises:
            InputDataError: if `state` comes from another sampler, space or batch size, lacks a
                key, or holds a value of the wrong type; the sampler is then left untouched.
        """
        self._validate_state(state)
        self._rng.bit_generator.state = state["rng"]
        self._num_evaluations = int(state["num_evaluations"])
        self._num_updates = int(state["num_updates"])
        self.stats = dict(state["stats"])

    def _validate_state(self, state: Any) -> None:
        """Raise `InputDataError` unless `state` can be restored in full; changes nothing.

        Subclasses that add keys to `state_dict()` extend this (calling `super()` first) so that
        their `load_state_dict` cannot fail half-way.
        """
        if not isinstance(state, Mapping):
            raise InputDataError(
                f"`state` must be a dict from `state_dict()`; got {type(state).__name__}"
            )
        base_keys = ("sampler", "space", "batch_size", "rng", "num_evaluations", "num_updates",
                     "stats")
        missing = [key for key in base_keys if key not in state]
        if missing:
            raise InputDataError(
                f"`state` must have the keys of `state_dict()`; got no {missing} (keys present: "
                f"{sorted(map(str, state))})"
            )
        if not isinstance(state["sampler"], str) or state["sampler"] != self.name:
            raise InputDataError(
                f"`state['sampler']` must be {self.name!r} for this sampler; got "
                f"{state['sampler']!r}"
            )
        if not self.space.matches_config(state["space"]):
            raise InputDataError(
                f"`state['space']` must describe this sampler's space {self.space!r}; got "
                f"{_short(state['space'])}"
            )
        batch_size = state["batch_size"]
        if not isinstance(batch_size, (int, np.integer)) or isinstance(batch_size, bool) or (
                batch_size != self.batch_size):
            raise InputDataError(
                f"`state['batch_size']` must equal this sampler's batch_size {self.batch_size}; "
                f"got {state['batch_size']!r}"
            )
        for key in ("num_evaluations", "num_updates"):
            check_positive_int(state[key], f"state['{key}']", minimum=0)
        stats = state["stats"]
        if not isinstance(stats, Mapping) or not all(
            isinstance(k, str) and isinstance(v, (int, float, np.number))
            and not isinstance(v, (bool, np.bool_)) for k, v in stats.items()
        ):
            raise InputDataError(
                f"`state['stats']` must be a dict of str -> number; got {_short(stats)}"
            )
        probe = type(self._rng.bit_generator)()
        try:
            probe.state = state["rng"]
        except (TypeError, ValueError, KeyError) as exc:
            raise InputDataError(
                f"`state['rng']` must be a {type(self._rng.bit_generator).__name__} state from "
                f"`state_dict()`; got {_short(state['rng'])} ({exc})"
            ) from exc

    def describe(self) -> dict[str, Any]:
        """The sampler as configured, for run records: its registered name, class, and every
        public setting it holds (numbers, strings and flags as they are; acquisition functions
        and selectors by their repr; the risk model by its name and settings)."""
        out: dict[str, Any] = {"sampler": getattr(self, "name", None), "class": type(self).__name__}
        for key, value in vars(self).items():
            if key.startswith("_") or key in ("space", "stats"):
                continue
            if value is None or isinstance(value, (bool, int, float, str)):
                out[key] = value
            elif hasattr(value, "settings") and hasattr(value, "name"):  # a risk model
                out[key] = {"name": value.name, **value.settings()}
            elif callable(value):
                out[key] = repr(value)
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(space={self.space!r}, batch_size={self.batch_size})"


def _short(value: Any, limit: int = 120) -> str:
    """`repr` cut to `limit` characters: a state may hold a whole task table."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
