"""Feed a task sampler's tasks to the episodes of task-conditioned Gymnasium envs.

A task-conditioned env takes its task at reset (`reset(options={"task": task})`) and reports it in
`info["task"]`; `TaskConditionedWrapper` gives that contract to any env that only has a
`set_task(task)` method. Three pieces connect such envs to a `TaskSampler`:

- `TaskFeeder` does the bookkeeping and knows nothing about envs. It hands out tasks one at a time
  (`issue`) from batches drawn with `sampler.sample()`, each task under a unique integer *ticket*;
  is told when the episode of a ticket starts and finishes (with its return); and when every task
  of a batch has finished it calls `sampler.update(tasks, -returns)` and reports a
  `CompletedBatch` (tasks, returns, lengths and the sampler's weights, e.g. DRM's 0/1 mask) to its
  listeners. A ticket reaches exactly one *complete* episode: an episode cut short (a manual
  reset, a resumed run) puts its ticket back at the front of the queue.
- `TaskSlotWrapper` wraps each sub-env. It holds one *deck* slot: the (ticket, task) the next
  episode will run. At reset it takes the deck task (so a task never changes mid-episode), runs
  the episode with it and writes `info["pdts_ticket"]` on reset and every step; at the last step
  of an episode it adds `info["pdts_done_ticket"]`, `info["pdts_return"]` and
  `info["pdts_length"]` (its own accounting: the undiscounted sum of the rewards it passed on).
- `TaskFeedingVectorEnv` wraps a Gymnasium `VectorEnv` (Sync or Async, every autoreset mode) of
  such sub-envs and drives the feeder from `reset`/`step`, so user code stays a plain loop.

Autoreset modes (gymnasium >= 1.0): with ``NEXT_STEP`` (the default) and ``DISABLED`` the env
that ends at step t resets at step t+1 (or at the user's masked reset), so its deck is filled
right after step t ("lazy": no task is drawn before it is needed). With ``SAME_STEP`` the reset
happens inside step t, before any wrapper code can see that the episode ended, so every deck is
kept filled one episode ahead ("prefetch"); at the end up to `num_envs` tasks are left on deck
(never run, `feeder.unfinished`). Episode boundaries are read from the tickets in `info`, never
from the mode, and every step that is an actual transition (not a NEXT_STEP reset step) is
counted in `feeder.num_steps`.

Pitfalls this avoids: `VectorEnv.set_attr` with a misspelt name silently creates a new attribute
(the wrapper checks that every sub-env has a `TaskSlotWrapper` first, through `get_attr`, which
raises); a task set mid-episode would take effect at once (decks are applied only at reset); and
in NEXT_STEP mode the step after `done` is a reset whose reward (0) belongs to no episode.

Batches overlap: with `n` sub-envs the next batch is drawn while the last episodes of the
previous one still run, so `sampler.update` of batch k can come after `sample()` of batch k+1,
and batches can complete out of order (samplers accept any batch). Warm-up: `warmup_steps > 0`
draws batches uniformly from the sampler's task space (the authors' MPTS/PDTS warm-up) until
`num_steps` transitions have been made; the sampler is still updated on them (its risk learner
trains), but its `num_evaluations` does not count them (`feeder.tasks_issued` does).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdts.errors import InputDataError, MissingDependencyError
from pdts.samplers.base import TaskSampler
from pdts.seeding import SeedLike, numpy_rng, seed_sequence
from pdts.spaces import TaskSpace

try:
    import gymnasium
    from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise MissingDependencyError(
        "pdts.integrations.gymnasium needs gymnasium>=1.0: pip install 'pdts[gym]'"
    ) from exc

TICKET_KEY = "pdts_ticket"
DONE_KEY = "pdts_done_ticket"
RETURN_KEY = "pdts_return"
LENGTH_KEY = "pdts_length"
UNTRACKED = -1  # ticket of an episode the feeder did not hand a task to

__all__ = [
    "DONE_KEY",
    "LENGTH_KEY",
    "RETURN_KEY",
    "TICKET_KEY",
    "UNTRACKED",
    "CompletedBatch",
    "TaskConditionedWrapper",
    "TaskFeeder",
    "TaskFeedingVectorEnv",
    "TaskSlotWrapper",
    "check_task_slots",
    "task_env_fns",
]


@dataclass
class CompletedBatch:
    """One sampler batch whose every task has finished its episode.

    `weights` is what `sampler.update(tasks, -returns)` returned (ERM/MPTS/PDTS: ones; DRM: 1 for
    the worst `B`, 0 for the rest; GDRM: `n * softmax(eta * risk)`).
    """

    batch: int
    tickets: np.ndarray  # (n,) int64
    tasks: np.ndarray  # (n, d) float64, physical units
    returns: np.ndarray  # (n,) float64
    lengths: np.ndarray  # (n,) int64, transitions per episode
    weights: np.ndarray  # (n,) float64
    warmup: bool  # drawn uniformly during the warm-up

    @property
    def risks(self) -> np.ndarray:
        return -self.returns


class TaskFeeder:
    """Hands out a sampler's tasks one episode at a time and feeds back batch results.

    Args:
        sampler: any `pdts` `TaskSampler`.
        warmup_steps: draw batches uniformly until `num_steps` reaches this (0: never).
        seed: seed of the warm-up stream (the sampler keeps its own streams).

    Life of a ticket: `issue()` -> `start(ticket)` when its episode begins -> `finish(ticket,
    episode_return, length)` when it ends; `abandon(tickets)` puts started-but-unfinished or
    issued-but-unstarted tickets back at the front of the queue.
    """

    def __init__(self, sampler: TaskSampler, *, warmup_steps: int = 0, seed: SeedLike = None
                 ) -> None:
        if not isinstance(sampler, TaskSampler):
            raise InputDataError(
                f"`sampler` must be a pdts TaskSampler; got {type(sampler).__name__}"
            )
        if isinstance(warmup_steps, bool) or not isinstance(warmup_steps, (int, np.integer)) \
                or warmup_steps < 0:
            raise InputDataError(f"`warmup_steps` must be an integer >= 0; got {warmup_steps!r}")
        self.sampler = sampler
        self.warmup_steps = int(warmup_steps)
        self._rng = numpy_rng(seed_sequence(seed))
        self._listeners: list[Callable[[CompletedBatch], None]] = []
        self._queue: deque[int] = deque()
        self._batches: dict[int, dict[str, Any]] = {}
        self._where: dict[int, tuple[int, int]] = {}  # unfinished ticket -> (batch, position)
        self._issued: set[int] = set()  # issued, not finished
        self._started: set[int] = set()  # started, not finished
        self._next_ticket = 0
        self._next_batch = 0
        self.num_steps = 0
        self.tasks_issued = 0
        self.episodes_started = 0
        self.episodes_finished = 0
        self.episodes_abandoned = 0
        self.batches_completed = 0
        self.last_batch: CompletedBatch | None = None

    @property
    def space(self) -> TaskSpace:
        return self.sampler.space

    @property
    def in_warmup(self) -> bool:
        return self.num_steps < self.warmup_steps

    @property
    def unfinished(self) -> list[int]:
        """Tickets handed out whose episode has not finished (running or on deck)."""
        return sorted(self._issued)

    @property
    def running(self) -> list[int]:
        """Tickets whose episode has started and not finished."""
        return sorted(self._started)

    def add_listener(self, listener: Callable[[CompletedBatch], None]) -> None:
        """Call `listener(batch)` whenever a batch completes (after `sampler.update`)."""
        self._listeners.append(listener)

    def count_steps(self, n: int) -> None:
        """Record `n` environment transitions (drives the warm-up)."""
        self.num_steps += int(n)

    def task_of(self, ticket: int) -> np.ndarray:
        batch, pos = self._lookup(ticket)
        return self._batches[batch]["tasks"][pos].copy()

    # ------------------------------------------------------------------ ticket life
    def issue(self) -> tuple[int, np.ndarray]:
        """The next (ticket, task); draws a new batch when the queue is empty."""
        if not self._queue:
            self._new_batch()
        ticket = self._queue.popleft()
        self._issued.add(ticket)
        self.tasks_issued += 1
        return ticket, self.task_of(ticket)

    def start(self, ticket: int) -> None:
        """The episode of `ticket` has begun (with its task)."""
        ticket = int(ticket)
        if ticket not in self._issued:
            raise InputDataError(
                f"ticket {ticket} must be issued and unfinished to start an episode; it was "
                "never issued, already finished, or is back in the queue"
            )
        if ticket in self._started:
            raise InputDataError(
                f"ticket {ticket} already runs in an episode; one task is delivered to exactly "
                "one episode (abandon the first episode before restarting it)"
            )
        self._started.add(ticket)
        self.episodes_started += 1

    def finish(self, ticket: int, episode_return: float, length: int = 0) -> list[CompletedBatch]:
        """The episode of `ticket` ended with `episode_return` after `length` transitions.

        Returns the batches this completes (0 or 1), after `sampler.update` ran on them.
        """
        ticket = int(ticket)
        if ticket not in self._started:
            raise InputDataError(
                f"ticket {ticket} must have a running episode to finish; got a ticket that did "
                "not start or already finished"
            )
        value = float(episode_return)
        if not np.isfinite(value):
            raise InputDataError(f"`episode_return` must be finite; got {episode_return!r}")
        batch_id, pos = self._where.pop(ticket)
        self._started.discard(ticket)
        self._issued.discard(ticket)
        self.episodes_finished += 1
        batch = self._batches[batch_id]
        batch["returns"][pos] = value
        batch["lengths"][pos] = int(length)
        batch["done"][pos] = True
        if not batch["done"].all():
            return []
        del self._batches[batch_id]
        returns = batch["returns"].copy()
        weights = np.asarray(self.sampler.update(batch["tasks"], -returns), dtype=np.float64)
        n = returns.shape[0]
        result = CompletedBatch(
            batch=batch_id, tickets=np.arange(batch["first"], batch["first"] + n, dtype=np.int64),
            tasks=batch["tasks"].copy(), returns=returns, lengths=batch["lengths"].copy(),
            weights=weights, warmup=bool(batch["warmup"]),
        )
        self.batches_completed += 1
        self.last_batch = result
        for listener in self._listeners:
            listener(result)
        return [result]

    def abandon(self, tickets: Iterable[int]) -> list[int]:
        """Put unfinished `tickets` back at the front of the queue (their episodes, if any, were
        cut short); they are handed out again, in ticket order, before any new task."""
        back = sorted({int(t) for t in tickets if int(t) != UNTRACKED})
        for ticket in back:
            if ticket not in self._issued:
                raise InputDataError(
                    f"ticket {ticket} must be issued and unfinished to be abandoned"
                )
        for ticket in reversed(back):
            if ticket in self._started:
                self._started.discard(ticket)
                self.episodes_abandoned += 1
            self._issued.discard(ticket)
            self._queue.appendleft(ticket)
        self.tasks_issued -= len(back)
        return back

    # ------------------------------------------------------------------ internals
    def _lookup(self, ticket: int) -> tuple[int, int]:
        if ticket not in self._where:
            raise InputDataError(f"ticket {ticket} is unknown or already finished")
        return self._where[ticket]

    def _new_batch(self) -> None:
        warm = self.in_warmup
        if warm:
            tasks = self.space.sample(self.sampler.evaluations_per_sample, self._rng)
        else:
            tasks = self.sampler.sample()
        tasks = np.array(tasks, dtype=np.float64, copy=True)
        n = tasks.shape[0]
        batch_id, first = self._next_batch, self._next_ticket
        self._batches[batch_id] = {
            "tasks": tasks, "first": first, "returns": np.full(n, np.nan),
            "lengths": np.zeros(n, dtype=np.int64), "done": np.zeros(n, dtype=bool),
            "warmup": warm,
        }
        for pos in range(n):
            self._where[first + pos] = (batch_id, pos)
            self._queue.append(first + pos)
        self._next_batch += 1
        self._next_ticket += n

    # ------------------------------------------------------------------ state
    def state_dict(self, *, include_sampler: bool = True) -> dict[str, Any]:
        """Everything needed to continue (by default with the sampler's own state)."""
        state = {
            "queue": list(self._queue),
            "batches": {k: {kk: (vv.copy() if isinstance(vv, np.ndarray) else vv)
                            for kk, vv in v.items()} for k, v in self._batches.items()},
            "issued": sorted(self._issued), "started": sorted(self._started),
            "next_ticket": self._next_ticket, "next_batch": self._next_batch,
            "rng": self._rng.bit_generator.state, "warmup_steps": self.warmup_steps,
            "counters": {k: getattr(self, k) for k in (
                "num_steps", "tasks_issued", "episodes_started", "episodes_finished",
                "episodes_abandoned", "batches_completed")},
        }
        if include_sampler:
            state["sampler"] = self.sampler.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any], *, requeue: bool = True) -> list[int]:
        """Restore a `state_dict()`. With `requeue` (the envs are fresh), every ticket that was
        handed out and not finished goes back to the front of the queue; returns those tickets
        (their partial episodes are lost: drop any transitions held for them)."""
        if "sampler" in state:
            self.sampler.load_state_dict(state["sampler"])
        self._queue = deque(int(t) for t in state["queue"])
        self._batches = {int(k): {kk: (vv.copy() if isinstance(vv, np.ndarray) else vv)
                                  for kk, vv in v.items()} for k, v in state["batches"].items()}
        self._where = {}
        for batch_id, batch in self._batches.items():
            for pos in np.flatnonzero(~batch["done"]):
                self._where[batch["first"] + int(pos)] = (batch_id, int(pos))
        self._issued = {int(t) for t in state["issued"]}
        self._started = {int(t) for t in state["started"]}
        self._next_ticket, self._next_batch = int(state["next_ticket"]), int(state["next_batch"])
        self._rng.bit_generator.state = state["rng"]
        self.warmup_steps = int(state["warmup_steps"])
        for key, value in state["counters"].items():
            setattr(self, key, int(value))
        return self.abandon(self._issued) if requeue else []


# ====================================================================== env wrappers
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
        self._task: np.ndarray | None = (None if default_task is None
                                         else self._validate(default_task))
        self._pending: np.ndarray | None = None

    def _validate(self, task: Any) -> np.ndarray:
        array = self.task_space.check(task, "task")
        if array.shape[0] != 1:
            raise InputDataError(f"`task` must be one task; got {array.shape[0]}")
        return array[0].copy()

    @property
    def task(self) -> np.ndarray | None:
        return None if self._task is None else self._task.copy()

    def set_task(self, task: Any) -> None:
        """Store `task` as pending: it is applied at the next reset."""
        self._pending = self._validate(task)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        options = dict(options) if options else None
        task = None
        if options is not None and "task" in options:
            given = options.pop("task")
            task = None if given is None else self._validate(given)
        if task is None and self._pending is not None:
            task = self._pending
        self._pending = None
        if task is not None:
            self._setter(task.copy())
            self._task = task
        obs, info = self.env.reset(seed=seed, options=options or None)
        return obs, self._with_task(info)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._with_task(info)

    def _with_task(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        if self._task is not None:
            info["task"] = self._task.copy()
        return info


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
        return self._ticket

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


# ====================================================================== vector env driver
class TaskFeedingVectorEnv(VectorWrapper):
    """A Gymnasium `VectorEnv` whose sub-env episodes run the tasks of a `TaskFeeder`.

    Args:
        env: a `SyncVectorEnv`/`AsyncVectorEnv` (any autoreset mode) whose sub-envs are wrapped in
            `TaskSlotWrapper` (see `task_env_fns`).
        feeder: a `TaskFeeder`, or a `TaskSampler` (a feeder is built with `feeder_options`).

    `reset()` and `step()` behave as the wrapped env's; finished batches arrive through
    `self.feeder.add_listener(...)` or `self.feeder.last_batch`. A full `reset()` in the middle
    of episodes abandons them (their tasks are run again from the start).
    """

    def __init__(self, env: VectorEnv, feeder: TaskFeeder | TaskSampler, **feeder_options: Any
                 ) -> None:
        super().__init__(env)
        if isinstance(feeder, TaskSampler):
            feeder = TaskFeeder(feeder, **feeder_options)
        elif feeder_options:
            raise InputDataError("`feeder_options` are only used when `feeder` is a sampler")
        if not isinstance(feeder, TaskFeeder):
            raise InputDataError(f"`feeder` must be a TaskFeeder or TaskSampler; got {feeder!r}")
        self.feeder = feeder
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self.autoreset_mode = AutoresetMode(mode) if not isinstance(mode, AutoresetMode) else mode
        n = self.num_envs
        self._current = [UNTRACKED] * n  # ticket of the running episode (or of the one that ended)
        self._running = [False] * n  # the current ticket's episode has not finished
        self._deck: list[int | None] = [None] * n
        self._needs_reset = np.zeros(n, dtype=bool)
        check_task_slots(self.env.get_attr)

    @property
    def prefetch(self) -> bool:
        return self.autoreset_mode == AutoresetMode.SAME_STEP

    def _fill(self, indices: Iterable[int]) -> None:
        values: list[Any] = [None] * self.num_envs
        for i in indices:
            if self._deck[i] is None:
                ticket, task = self.feeder.issue()
                self._deck[i] = ticket
                values[i] = (ticket, task)
        if any(v is not None for v in values):
            self.env.set_attr("pdts_deck", values)

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        options = dict(options) if options else {}
        mask = options.get("reset_mask")
        idx = list(range(self.num_envs)) if mask is None else [int(i) for i in np.flatnonzero(mask)]
        cut = [self._current[i] for i in idx if self._running[i]]
        self.feeder.abandon(cut)  # episodes cut short: their tasks go back to the queue
        for i in idx:
            self._running[i] = False
            self._current[i] = UNTRACKED
        if options.get("task") is None:
            self._fill(idx)
        obs, info = self.env.reset(seed=seed, options=options or None)
        self._read_starts(info, idx)
        self._needs_reset[idx] = False
        if self.prefetch:
            self._fill(range(self.num_envs))
        return obs, info

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, rewards, terminations, truncations, info = self.env.step(actions)
        n = self.num_envs
        stepped = np.ones(n, dtype=bool)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            stepped = ~self._needs_reset  # those envs were reset, not stepped
        self.feeder.count_steps(int(stepped.sum()))
        ended = self._read_ends(info.get("final_info") if self.prefetch else info)
        self._read_starts(info, range(n))
        done = np.logical_or(terminations, truncations)
        self._needs_reset = done & (self.autoreset_mode == AutoresetMode.NEXT_STEP)
        if self.prefetch:
            self._fill(range(n))
        else:
            self._fill(ended)
        return obs, rewards, terminations, truncations, info

    def _read_ends(self, info: dict[str, Any] | None) -> list[int]:
        if not info or DONE_KEY not in info:
            return []
        mask = info.get("_" + DONE_KEY, np.ones(self.num_envs, dtype=bool))
        ended = []
        for i in np.flatnonzero(mask):
            ticket = int(info[DONE_KEY][i])
            ended.append(int(i))
            if ticket == UNTRACKED:
                continue
            if not self._running[i] or ticket != self._current[i]:
                raise InputDataError(
                    f"sub-env {i} ended ticket {ticket} but runs {self._current[i]}: the feeder "
                    "lost track of episode boundaries"
                )
            self.feeder.finish(ticket, float(info[RETURN_KEY][i]), int(info[LENGTH_KEY][i]))
            self._running[i] = False
        return ended

    def _read_starts(self, info: dict[str, Any], indices: Iterable[int]) -> None:
        if TICKET_KEY not in info:
            raise InputDataError(
                "info must hold 'pdts_ticket' for every sub-env: wrap each sub-env in "
                "TaskSlotWrapper"
            )
        mask = info.get("_" + TICKET_KEY, np.ones(self.num_envs, dtype=bool))
        for i in indices:
            if not mask[i]:
                continue
            ticket = int(info[TICKET_KEY][i])
            if ticket == self._current[i]:
                continue  # same episode (or the step that ended it)
            if ticket != UNTRACKED:
                if ticket != self._deck[i]:
                    raise InputDataError(
                        f"sub-env {i} started ticket {ticket}, but its deck held {self._deck[i]}"
                    )
                self.feeder.start(ticket)
                self._deck[i] = None
            self._current[i] = ticket
            self._running[i] = ticket != UNTRACKED
