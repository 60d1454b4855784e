"""Gymnasium wrappers that give an env the pdts task contract and a per-sub-env task slot.

- `TaskConditionedWrapper` gives the contract of `pdts.envs` (task at reset, `info["task"]`) to an
  env that only has a `set_task(task)` method; the rules are `pdts.envs._task.TaskContract`'s.
- `TaskSlotWrapper` wraps each sub-env of a vector env. It holds one *deck* slot: the (ticket,
  task) the next episode will run. At reset it takes the deck task (so a task never changes
  mid-episode), runs the episode with it and writes `info["pdts_ticket"]` on reset and every
  step; at the last step of an episode it adds `info["pdts_done_ticket"]`, `info["pdts_return"]`
  and `info["pdts_length"]` (its own accounting: the undiscounted sum of the rewards it passed
  on). Tickets come from a `pdts.feeding.TaskFeeder`.

Pitfall this avoids: `VectorEnv.set_attr` with a misspelt name silently creates a new attribute, so
`check_task_slots` verifies through `get_attr` (which raises) that every sub-env has a
`TaskSlotWrapper` before anything is set.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np

from pdts.envs._task import TaskContract
from pdts.errors import InputDataError
from pdts.feeding import DONE_KEY, LENGTH_KEY, RETURN_KEY, TICKET_KEY, UNTRACKED
from pdts.spaces import TaskSpace

__all__ = ["TaskConditionedWrapper", "TaskSlotWrapper", "check_task_slots", "task_env_fns"]


class TaskConditionedWrapper(gymnasium.Wrapper):
    """Give the pdts task contract to an env that only has a `set_task(task)` method.

    Args:
        env: the user's env.
        task_space: the env's task space (default: `env.unwrapped.task_space`).
        set_task: name of the env's method (default "set_task"), or a callable
            `set_task(unwrapped_env, task)`.
        default_task: the task the env runs before any is given (reported in `info["task"]`).

    Contract given: `reset(options={"task": t})` (or a pending `wrapper.set_task(t)`) calls the
    env's setter right *before* the env's own reset, never mid-episode; the task is sticky; every
    `info` holds `info["task"]` (float64, physical units) once a task is known. The setter may
    apply the task immediately (the wrapper only calls it at reset).

    >>> env = TaskConditionedWrapper(MyEnv(), task_space=pdts.Box([0.5], [2.0]))  # doctest: +SKIP
    """

    def __init__(self, env: gymnasium.Env, task_space: TaskSpace | None = None, *,
                 set_task: str | Callable[[Any, np.ndarray], None] = "set_task",
                 default_task: Any = None) -> None:
        super().__init__(env)
        space = task_space if task_space is not None else getattr(env.unwrapped, "task_space",
                                                                  None)
        if not isinstance(space, TaskSpace):
            raise InputDataError(
                "`task_space` must be a pdts TaskSpace (e.g. pdts.Box), given or as "
                f"`env.unwrapped.task_space`; got {type(space).__name__}"
            )
        self.task_space = space
        if callable(set_task):
            self._setter: Callable[[np.ndarray], None] = lambda t: set_task(self.env.unwrapped, t)
        else:
            method = getattr(env.unwrapped, str(set_task), None)
            if not callable(method):
                raise InputDataError(
                    f"`set_task` must name a method of the env or be a callable; "
                    f"{type(env.unwrapped).__name__} has no method {set_task!r}"
                )
            self._setter = method
        self._contract = TaskContract(space, default_task)

    @property
    def task(self) -> np.ndarray | None:
        return self._contract.task

    def set_task(self, task: Any) -> None:
        """Store `task` as pending: it is applied at the next reset."""
        self._contract.set_pending(task)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        options = dict(options) if options else {}
        task = self._contract.begin_episode(options.pop("task", None))
        if task is not None:
            self._setter(task)
        obs, info = self.env.reset(seed=seed, options=options or None)
        return obs, {**info, **self._contract.info()}

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, **self._contract.info()}


class TaskSlotWrapper(gymnasium.Wrapper):
    """Per-sub-env deck slot: the next episode runs the task on deck (see the module docstring).

    The wrapped env must follow the task contract (`reset(options={"task": ...})`, `info["task"]`);
    wrap a `set_task`-only env in `TaskConditionedWrapper` first. Put this wrapper outside
    `TimeLimit` so it sees truncations. A reset with an explicit `options["task"]` runs that task
    untracked (ticket -1) and leaves the deck alone; a reset with an empty deck runs untracked too.
    """

    pdts_task_slot = True  # marker checked (through get_attr) before any set_attr

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self._deck: tuple[int, np.ndarray] | None = None
        self._ticket = UNTRACKED
        self._return = 0.0
        self._length = 0

    # deck access: a property (for VectorEnv.set_attr) and methods (for SB3's env_method)
    @property
    def pdts_deck(self) -> tuple[int, np.ndarray] | None:
        return self._deck

    @pdts_deck.setter
    def pdts_deck(self, value: tuple[int, Any] | None) -> None:
        if value is None:  # "leave this sub-env's deck as it is"
            return
        ticket, task = value
        self._deck = (int(ticket), np.array(task, dtype=np.float64, copy=True))

    def pdts_set_deck(self, ticket: int, task: Any) -> None:
        self.pdts_deck = (ticket, task)

    def pdts_swap_deck(self, ticket: int, task: Any) -> int:
        """Put (ticket, task) on deck; returns the ticket of the running episode."""
        self.pdts_deck = (ticket, task)
        return self._ticket

    def pdts_current_ticket(self) -> int:
        """Ticket of the running (or just ended) episode; -1 when untracked."""
        return self._ticket

    def pdts_episode_length(self) -> int:
        """Transitions of the running episode so far."""
        return self._length

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        options = dict(options) if options else {}
        delivered = None
        if options.get("task") is not None:
            ticket = UNTRACKED
        elif self._deck is not None:
            ticket, delivered = self._deck
            self._deck = None
            options["task"] = delivered.copy()
        else:
            ticket = UNTRACKED
        obs, info = self.env.reset(seed=seed, options=options or None)
        info = dict(info)
        if delivered is not None:
            reported = info.get("task")
            if reported is None or not np.allclose(np.asarray(reported, dtype=np.float64),
                                                   delivered, rtol=1e-6, atol=1e-9):
                raise InputDataError(
                    "the env must run the task given in reset(options={'task': ...}) and report "
                    f"it in info['task']; delivered {delivered.tolist()}, info['task'] = "
                    f"{None if reported is None else np.asarray(reported).tolist()} (wrap an env "
                    "that only has set_task in pdts.integrations.gymnasium.TaskConditionedWrapper)"
                )
        self._ticket, self._return, self._length = ticket, 0.0, 0
        info[TICKET_KEY] = ticket
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        self._length += 1
        info = dict(info)
        info[TICKET_KEY] = self._ticket
        if terminated or truncated:
            info[DONE_KEY] = self._ticket
            info[RETURN_KEY] = self._return
            info[LENGTH_KEY] = self._length
        return obs, reward, terminated, truncated, info


def task_env_fns(make_env: Callable[[], gymnasium.Env], num_envs: int
                 ) -> list[Callable[[], gymnasium.Env]]:
    """`num_envs` thunks building `TaskSlotWrapper(make_env())`, for `SyncVectorEnv`,
    `AsyncVectorEnv` or SB3's `DummyVecEnv`/`SubprocVecEnv`."""
    if not callable(make_env):
        raise InputDataError(f"`make_env` must be a callable returning an env; got {make_env!r}")

    def thunk() -> gymnasium.Env:
        return TaskSlotWrapper(make_env())

    return [thunk for _ in range(int(num_envs))]


def check_task_slots(get_attr: Callable[[str], Sequence[Any]]) -> None:
    """Raise a clear error unless every sub-env has a `TaskSlotWrapper` (checked with `get_attr`,
    which fails on a missing name, before any `set_attr`, which would silently create one)."""
    try:
        marks = get_attr("pdts_task_slot")
    except AttributeError as exc:
        raise InputDataError(
            "every sub-env must be wrapped in pdts.integrations.gymnasium.TaskSlotWrapper (e.g. "
            "build the vector env from task_env_fns(make_env, n))"
        ) from exc
    if not all(bool(m) for m in marks):
        raise InputDataError("every sub-env must be wrapped in TaskSlotWrapper")
