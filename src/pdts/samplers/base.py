"""The one interface every task sampler implements.

A sampler runs inside the user's training loop::

    tasks = sampler.sample()                  # (n, d) tasks to evaluate, in the space's units
    risks = evaluate(tasks)                   # higher = harder, e.g. query loss or -return
    weights = sampler.update(tasks, risks)    # (n,) per-task training weights
    train_on(tasks, risks, weights)

`update` accepts any batch of tasks inside the space, not only the last `sample()`: a partial
batch when some episodes are still running, or tasks evaluated elsewhere. Each subclass documents
what it does with such a batch.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from pdts.errors import InputDataError, as_float_array, check_positive_int
from pdts.seeding import SeedLike, numpy_rng, spawn
from pdts.spaces import TaskSpace


class TaskSampler(ABC):
    """Proposes tasks to train on and turns their realised risks into training weights.

    Args:
        space: the task space `p(tau)` is defined on.
        batch_size: `B`, the number of tasks the learner trains on per iteration.
        seed: root seed; every random stream of the sampler is spawned from it.

    Attributes:
        num_evaluations: tasks handed out by `sample()` so far (the evaluation cost).
        num_updates: calls to `update()` so far.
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
        self.num_evaluations = 0
        self.num_updates = 0
        self.stats: dict[str, float] = {}

    @property
    def evaluations_per_sample(self) -> int:
        """How many tasks one `sample()` asks the caller to evaluate."""
        return self.batch_size

    def sample(self) -> np.ndarray:
        """The tasks to evaluate this iteration: `evaluations_per_sample x d`, float64."""
        tasks = self._propose()
        self.num_evaluations += tasks.shape[0]
        return tasks

    def update(self, tasks: Any, risks: Any) -> np.ndarray:
        """Feed back realised risks (higher = harder); returns `n` per-task training weights."""
        tasks = self.space.check(tasks, "tasks")
        risks = as_float_array(risks, "risks")
        if risks.ndim != 1 or risks.shape[0] != tasks.shape[0]:
            raise InputDataError(
                f"`risks` must have shape ({tasks.shape[0]},), one per task; got shape "
                f"{tuple(risks.shape)}"
            )
        weights = self._observe(tasks, risks)
        self.num_updates += 1
        return weights

    @abstractmethod
    def _propose(self) -> np.ndarray:
        """Draw the next tasks."""

    @abstractmethod
    def _observe(self, tasks: np.ndarray, risks: np.ndarray) -> np.ndarray:
        """Learn from validated `n x d` tasks and `n` risks; return `n` weights."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly where this sampler stands."""
        return {
            "sampler": self.name,
            "space": self.space.to_config(),
            "batch_size": self.batch_size,
            "rng": self._rng.bit_generator.state,
            "num_evaluations": self.num_evaluations,
            "num_updates": self.num_updates,
            "stats": dict(self.stats),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a `state_dict()` taken from a sampler built with the same settings."""
        self._validate_state(state)
        self._rng.bit_generator.state = state["rng"]
        self.num_evaluations = int(state["num_evaluations"])
        self.num_updates = int(state["num_updates"])
        self.stats = dict(state["stats"])

    def _validate_state(self, state: dict[str, Any]) -> None:
        """Raise before anything is restored, so a rejected state leaves the sampler intact."""
        if state.get("sampler") != self.name:
            raise InputDataError(
                f"`state['sampler']` must be {self.name!r} for this sampler; got "
                f"{state.get('sampler')!r}"
            )
        if state.get("batch_size") != self.batch_size:
            raise InputDataError(
                f"`state['batch_size']` must equal this sampler's batch_size {self.batch_size}; "
                f"got {state.get('batch_size')!r}"
            )

    def __repr__(self) -> str:
        return f"{type(self).__name__}(space={self.space!r}, batch_size={self.batch_size})"
