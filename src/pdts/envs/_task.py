"""The task-conditioning contract shared by every pdts domain-randomisation env.

A task is a 1-d array of `d` physical identifiers (e.g. main engine power 13.0) that lies in the
env's `task_space` (a `pdts.spaces.Box`).

- `env.set_task(task)` validates the task and stores it as *pending*; it takes effect at the next
  `reset`, never mid-episode.
- `env.reset(options={"task": task})` sets the task for this and later episodes; it wins over a
  pending `set_task` (which is then dropped).
- The task is sticky: a `reset` without a new task keeps the current one. Before any task is
  given, the env runs its `default_task` (the reference environment of the paper).
- `info["task"]` (a float64 copy) is returned by `reset` and by every `step`; `env.task` is the
  task of the running episode.
- Pickling or deep-copying an env (gymnasium's `EzPickle`) rebuilds it from its constructor
  arguments and keeps the current and pending task, not the physics state: reset it after.

`TaskContract` holds this state (space, default, current and pending task) and its rules; the pdts
envs (through `TaskConditionedEnv`) and `pdts.integrations.gymnasium.TaskConditionedWrapper` (for
a user's env that only has a setter) both delegate to it, so the contract lives in one place.

Gymnasium 1.x wrappers no longer forward attributes, so on an env made by `gymnasium.make` call
`env.unwrapped.set_task(...)` (or `env.get_wrapper_attr("set_task")(...)`), or pass the task
through `reset(options={"task": ...})`, which works through any wrapper.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pdts.errors import InputDataError
from pdts.spaces import TaskSpace

__all__ = ["TaskConditionedEnv", "TaskContract"]


class TaskContract:
    """The task state of one env: its space, default, current and pending task.

    Args:
        space: the env's task space.
        default: the task run before any is given; `None` (only for wrapped user envs): unknown,
            then `task` is `None` and `info()` is empty until a task is given.
    """

    def __init__(self, space: TaskSpace, default: Any = None) -> None:
        if not isinstance(space, TaskSpace):
            raise InputDataError(
                f"`task_space` must be a pdts TaskSpace (e.g. pdts.Box); got {type(space).__name__}"
            )
        self.space = space
        self.default = None if default is None else self.validate(default)
        self._task = None if self.default is None else self.default.copy()
        self.pending: np.ndarray | None = None

    @property
    def task(self) -> np.ndarray | None:
        """The task of the running episode (a copy), `None` while unknown."""
        return None if self._task is None else self._task.copy()

    def validate(self, task: Any) -> np.ndarray:
        """`task` as a float64 array of shape `(d,)`, or a clear error."""
        array = self.space.check(task, "task")
        if array.shape[0] != 1:
            raise InputDataError(
                f"`task` must be one task of shape ({self.space.dim},); got {array.shape[0]} "
                f"tasks"
            )
        return array[0].copy()

    def set_pending(self, task: Any) -> None:
        """Validate `task` and keep it for the next episode."""
        self.pending = self.validate(task)

    def begin_episode(self, given: Any = None) -> np.ndarray | None:
        """Resolve the task of a new episode: `given` (from `options["task"]`) wins over a
        pending task, which is dropped either way; without both the current task is kept.
        Returns the new task (a copy), or `None` when the current one is kept."""
        task = self.validate(given) if given is not None else self.pending
        self.pending = None
        if task is None:
            return None
        self._task = task
        return task.copy()

    def info(self) -> dict[str, np.ndarray]:
        """What every `reset`/`step` adds to `info`: `{"task": copy}` once the task is known."""
        return {} if self._task is None else {"task": self._task.copy()}

    def restore(self, task: Any, pending: Any) -> None:
        """Set the current and pending task from a pickled state (already validated once)."""
        if task is not None:
            self._task = np.asarray(task, dtype=np.float64).copy()
        self.pending = None if pending is None else np.asarray(pending, dtype=np.float64).copy()


class TaskConditionedEnv:
    """Mixin that gives an env the task contract; subclasses apply the task in `_apply_task`.

    A subclass defines a class attribute `task_space` (the default space) and `DEFAULT_TASK`, may
    shadow `task_space` per instance (e.g. a wider evaluation range), calls `_init_task()` at the
    end of its constructor, `_begin_reset(options)` at the start of `reset`, and adds
    `self._task_info()` to every `info` it returns.
    """

    task_space: TaskSpace
    DEFAULT_TASK: tuple[float, ...]
    _contract: TaskContract

    # --- public API -------------------------------------------------------------------------
    @property
    def default_task(self) -> np.ndarray:
        """The task used until another is given (the reference env of the paper)."""
        return self._contract.default.copy()  # type: ignore[union-attr]

    @property
    def task(self) -> np.ndarray:
        """The task (physical units) of the current episode."""
        return self._contract.task  # type: ignore[return-value]

    def set_task(self, task: Any) -> None:
        """Store `task` (shape `d`, physical units) as pending; it takes effect at the next reset.

        Raises:
            InputDataError: if the task has the wrong shape, is not finite, or lies outside
                `task_space`.
        """
        self._contract.set_pending(task)

    # --- helpers for subclasses -----------------------------------------------------------
    def _init_task(self) -> None:
        self._contract = TaskContract(self.task_space, np.asarray(self.DEFAULT_TASK, np.float64))
        self._apply_task(self._contract.task)

    def _begin_reset(self, options: dict[str, Any] | None) -> None:
        """Resolve which task the new episode runs (options > pending > current) and apply it."""
        self._contract.begin_episode(None if options is None else options.get("task"))
        self._apply_task(self._contract.task)

    def _task_info(self) -> dict[str, np.ndarray]:
        return self._contract.info()

    # --- pickling: EzPickle rebuilds the env from its constructor args; keep the task too -----
    def __getstate__(self) -> dict[str, Any]:
        state = dict(super().__getstate__())  # type: ignore[misc]
        state["_pdts_task"] = self._contract.task
        state["_pdts_pending_task"] = (
            None if self._contract.pending is None else self._contract.pending.copy()
        )
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        task = state.pop("_pdts_task", None)
        pending = state.pop("_pdts_pending_task", None)
        super().__setstate__(state)  # type: ignore[misc]
        self._contract.restore(task, pending)
        self._apply_task(self._contract.task)

    def _apply_task(self, task: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
