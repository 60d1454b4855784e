"""Which sampled task goes to which episode: the env-free bookkeeping of task feeding.

An RL learner evaluates a task by running one episode with it; in the paper's algorithm "PDTS for
Domain Randomization" (appendix, pseudo algorithms) the sampler proposes a batch of tasks and is
given their risks (-return) once every task of the batch has been evaluated. This module keeps that ledger without importing any RL library, so the
Gymnasium vector env (`pdts.integrations.gymnasium`) and the SB3 callback (`pdts.integrations.sb3`)
share it.

- `TaskFeeder` hands out tasks one at a time (`issue`) from batches drawn with `sampler.sample()`,
  each under a unique integer *ticket*; it is told when the episode of a ticket starts and
  finishes (with its return); when every task of a batch has finished it calls
  `sampler.update(tasks, -returns)` and reports a `CompletedBatch` (tasks, returns, lengths and
  the sampler's weights, e.g. DRM's 0/1 mask) to its listeners. A ticket reaches exactly one
  *complete* episode: an episode cut short (a manual reset, a resumed run) puts its ticket back at
  the front of the queue.
- `SlotTracker` follows `n` env slots (the sub-envs of a vector env). Each slot runs one episode
  (`current`) and holds the ticket its next episode will run (`deck`); the tracker fills decks
  from the feeder and checks every start and end it is told about against them, so a task that
  reaches the wrong episode is an error, not a silent mix-up.

Batches overlap: with `n` slots the next batch is drawn while the last episodes of the previous one
still run, so `sampler.update` of batch k can come after `sample()` of batch k+1, and batches can
complete out of order (samplers accept any batch). Warm-up: `warmup_steps > 0` draws batches
uniformly from the sampler's task space (the authors' MPTS/PDTS warm-up) until `num_steps`
transitions have been made; the sampler is still updated on them (its risk learner trains), but
its `num_evaluations` does not count them (`feeder.tasks_issued` does).

The keys below are what an episode reports in its `info` (see `TaskSlotWrapper`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdts.errors import InputDataError
from pdts.samplers.base import TaskSampler
from pdts.seeding import SeedLike, numpy_rng, seed_sequence
from pdts.spaces import TaskSpace

TICKET_KEY = "pdts_ticket"  # ticket of the episode this reset/step belongs to
DONE_KEY = "pdts_done_ticket"  # on an episode's last step: the ticket that ended
RETURN_KEY = "pdts_return"  # ... its undiscounted return
LENGTH_KEY = "pdts_length"  # ... and its number of transitions
UNTRACKED = -1  # ticket of an episode the feeder did not hand a task to

__all__ = [
    "DONE_KEY",
    "LENGTH_KEY",
    "RETURN_KEY",
    "TICKET_KEY",
    "UNTRACKED",
    "CompletedBatch",
    "OpenBatch",
    "SlotTracker",
    "TaskFeeder",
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


@dataclass(frozen=True)
class OpenBatch:
    """A batch still waiting for some of its episodes (a read-only view)."""

    batch: int
    tickets: np.ndarray  # (n,) int64
    finished: np.ndarray  # (n,) bool
    lengths: np.ndarray  # (n,) int64, 0 where not finished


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

    @property
    def queued(self) -> list[int]:
        """Tickets drawn from the sampler and not handed out (yet, or again), in hand-out order."""
        return list(self._queue)

    @property
    def tickets_drawn(self) -> int:
        """Tickets ever drawn: tickets are 0, 1, ..., `tickets_drawn - 1`."""
        return self._next_ticket

    @property
    def open_batches(self) -> list[OpenBatch]:
        """Batches drawn and not yet judged, in drawing order."""
        return [
            OpenBatch(batch=k, tickets=np.arange(b["first"], b["first"] + b["done"].shape[0],
                                                 dtype=np.int64),
                      finished=b["done"].copy(), lengths=b["lengths"].copy())
            for k, b in sorted(self._batches.items())
        ]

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


class SlotTracker:
    """The episode each of `num_slots` env slots runs, and the ticket on its deck.

    Args:
        feeder: the `TaskFeeder` whose tickets the slots run.
        num_slots: number of env slots (sub-envs).

    A slot's deck holds the ticket of its *next* episode (`None`: empty). `fill` issues tickets
    for empty decks (the caller puts the tasks on the envs' decks); `start(i, ticket)` records
    the ticket an env reports for a new episode, which must be the one on its deck (or
    `UNTRACKED`); `end` finishes a running episode with its return; `cut` abandons running
    episodes (e.g. a manual reset) and `release` abandons everything (running and on deck), so
    the feeder hands those tickets out again first.
    """

    def __init__(self, feeder: TaskFeeder, num_slots: int) -> None:
        if not isinstance(feeder, TaskFeeder):
            raise InputDataError(f"`feeder` must be a TaskFeeder; got {type(feeder).__name__}")
        n = int(num_slots)
        if n < 1:
            raise InputDataError(f"`num_slots` must be >= 1; got {num_slots!r}")
        self.feeder = feeder
        self.num_slots = n
        self.current = [UNTRACKED] * n  # ticket of the running episode (or of the one that ended)
        self.running = [False] * n  # the current ticket's episode has not finished
        self.deck: list[int | None] = [None] * n

    def fill(self, indices: Iterable[int]) -> dict[int, tuple[int, np.ndarray]]:
        """Issue a ticket for every empty deck among `indices`; returns {slot: (ticket, task)}."""
        dealt: dict[int, tuple[int, np.ndarray]] = {}
        for i in indices:
            if self.deck[i] is None:
                ticket, task = self.feeder.issue()
                self.deck[i] = ticket
                dealt[int(i)] = (ticket, task)
        return dealt

    def start(self, i: int, ticket: int) -> bool:
        """Slot `i` reports `ticket` for its episode; returns whether a new episode began (the
        same ticket as the current one is the same episode)."""
        ticket = int(ticket)
        if ticket == self.current[i]:
            return False
        if ticket != UNTRACKED:
            if ticket != self.deck[i]:
                raise InputDataError(
                    f"sub-env {i} started ticket {ticket}, but its deck held {self.deck[i]}"
                )
            self.feeder.start(ticket)
            self.deck[i] = None
        self.current[i] = ticket
        self.running[i] = ticket != UNTRACKED
        return True

    def end(self, i: int, ticket: int, episode_return: float, length: int
            ) -> list[CompletedBatch]:
        """Slot `i` ended the episode of `ticket` (which must be the one it runs)."""
        ticket = int(ticket)
        if ticket == UNTRACKED and not self.running[i]:
            return []
        if not self.running[i] or ticket != self.current[i]:
            raise InputDataError(
                f"sub-env {i} ended ticket {ticket} but runs "
                f"{self.current[i] if self.running[i] else 'no tracked episode'}: the feeder "
                "lost track of episode boundaries (is every sub-env wrapped in TaskSlotWrapper?)"
            )
        self.running[i] = False
        return self.feeder.finish(ticket, float(episode_return), int(length))

    def cut(self, indices: Iterable[int]) -> list[int]:
        """The episodes of slots `indices` stop unfinished: their tickets go back to the queue."""
        indices = list(indices)
        back = self.feeder.abandon([self.current[i] for i in indices if self.running[i]])
        for i in indices:
            self.running[i] = False
            self.current[i] = UNTRACKED
        return back

    def release(self) -> list[int]:
        """Abandon every running episode and every deck (the envs are about to be rebuilt or
        reset behind the tracker's back); returns the tickets put back."""
        decks = [t for t in self.deck if t is not None]
        back = self.feeder.abandon(
            [t for t, r in zip(self.current, self.running) if r] + decks)
        self.current = [UNTRACKED] * self.num_slots
        self.running = [False] * self.num_slots
        self.deck = [None] * self.num_slots
        return back
