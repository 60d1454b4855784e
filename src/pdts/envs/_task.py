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

Gymnasium 1.x wrappers no longer forward attributes, so on an env made by `gymnasium.make` call
`env.unwrapped.set_task(...)` (or `env.get_wrapper_attr("set_task")(...)`), or pass the task
through `reset(options={"task": ...})`, which works through any wrapper.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pdts.errors import InputDataError
from pdts.spaces import Box


class TaskConditionedEnv:
    """Mixin that implements the task contract; subclasses apply the task in `_apply_task`.

    A subclass defines a class attribute `task_space` (the default space) and `DEFAULT_TASK`, may
    shadow `task_space` per instance (e.g. a wider evaluation range), calls `_init_task()` at the
    end of its constructor, `_begin_reset(options)` at the start of `reset`, and adds
    `self._task_info()` to every `info` it returns.
    """

    task_space: Box
    DEFAULT_TASK: tuple[float, ...]

    # --- public API -------------------------------------------------------------------------
    @property
    def default_task(self) -> np.ndarray:
        """The task used until another is given (the reference env of the paper)."""
        return self._default_task.copy()

    @property
    def task(self) -> np.ndarray:
        """The task (physical units) of the current episode."""
        return self._task.copy()

    def set_task(self, task: Any) -> None:
        """Store `task` (shape `d`, physical units) as pending; it takes effect at the next reset.

        Raises:
            InputDataError: if the task has the wrong shape, is not finite, or lies outside
                `task_space`.
        """
        self._pending_task = self._validate_task(task)

    # --- helpers for subclasses -----------------------------------------------------------
    def _init_task(self) -> None:
        self._default_task = self._validate_task(np.asarray(self.DEFAULT_TASK, dtype=np.float64))
        self._task = self._default_task.copy()
        self._pending_task: np.ndarray | None = None
        self._apply_task(self._task)

    def _validate_task(self, task: Any) -> np.ndarray:
        array = self.task_space.check(task, "task")
        if array.shape[0] != 1:
            raise InputDataError(
                f"`task` must be one task of shape ({self.task_space.dim},); got {array.shape[0]} "
                f"tasks"
            )
        return array[0].copy()

    def _begin_reset(self, options: dict[str, Any] | None) -> None:
        """Resolve which task the new episode runs (options > pending > current) and apply it."""
        task = None
        if options is not None and options.get("task") is not None:
            task = self._validate_task(options["task"])
        elif self._pending_task is not None:
            task = self._pending_task
        self._pending_task = None
        if task is not None:
            self._task = task
        self._apply_task(self._task)

    # --- pickling: EzPickle rebuilds the env from its constructor args; keep the task too -----
    def __getstate__(self) -> dict[str, Any]:
        state = dict(super().__getstate__())  # type: ignore[misc]
        state["_pdts_task"] = self._task.copy()
        state["_pdts_pending_task"] = (
            None if self._pending_task is None else self._pending_task.copy()
        )
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        task = state.pop("_pdts_task", None)
        pending = state.pop("_pdts_pending_task", None)
        super().__setstate__(state)  # type: ignore[misc]
        if task is not None:
            self._task = np.asarray(task, dtype=np.float64).copy()
            self._apply_task(self._task)
        self._pending_task = None if pending is None else np.asarray(pending, dtype=np.float64)

    def _task_info(self) -> dict[str, np.ndarray]:
        return {"task": self._task.copy()}

    def _apply_task(self, task: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class ExplainedRender:
    """Mixin for MuJoCo envs: a rendering failure says which backend is missing."""

    def render(self) -> Any:
        try:
            return super().render()  # type: ignore[misc]
        except Exception as exc:  # pragma: no cover - depends on the machine's OpenGL
            raise RuntimeError(
                f"{type(self).__name__} could not render with render_mode="
                f"{getattr(self, 'render_mode', None)!r}; MuJoCo rendering needs an OpenGL "
                "backend (e.g. MUJOCO_GL=egl or osmesa)"
            ) from exc
