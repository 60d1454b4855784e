"""`TaskFeedingVectorEnv`: a Gymnasium `VectorEnv` whose sub-env episodes run a sampler's tasks.

It wraps a `SyncVectorEnv`/`AsyncVectorEnv` of `TaskSlotWrapper` sub-envs and keeps a
`pdts.feeding.SlotTracker` in step with the tickets the sub-envs report in `info`.

Autoreset modes (gymnasium >= 1.0): with ``NEXT_STEP`` (the default) and ``DISABLED`` the env
that ends at step t resets at step t+1 (or at the user's masked reset), so its deck is filled
right after step t ("lazy": no task is drawn before it is needed). With ``SAME_STEP`` the reset
happens inside step t, before any wrapper code can see that the episode ended, so every deck is
kept filled one episode ahead ("prefetch"); at the end up to `num_envs` tasks are left on deck
(never run, `feeder.unfinished`). Episode boundaries are read from the tickets in `info`, never
from the mode, and every step that is an actual transition (not a NEXT_STEP reset step) is
counted in `feeder.num_steps`; the reward (0) of a NEXT_STEP reset step belongs to no episode.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from pdts.errors import InputDataError
from pdts.feeding import DONE_KEY, LENGTH_KEY, RETURN_KEY, TICKET_KEY, SlotTracker, TaskFeeder
from pdts.integrations.gymnasium.wrappers import check_task_slots
from pdts.samplers.base import TaskSampler

__all__ = ["TaskFeedingVectorEnv"]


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
        self.slots = SlotTracker(feeder, self.num_envs)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        check_task_slots(self.env.get_attr)

    @property
    def prefetch(self) -> bool:
        return self.autoreset_mode == AutoresetMode.SAME_STEP

    @property
    def awaiting_reset(self) -> np.ndarray:
        """Sub-envs whose episode ended at the last step and that reset at the next (NEXT_STEP)."""
        return self._needs_reset.copy()

    def _fill(self, indices: Iterable[int]) -> None:
        dealt = self.slots.fill(indices)
        if dealt:
            values: list[Any] = [dealt.get(i) for i in range(self.num_envs)]
            self.env.set_attr("pdts_deck", values)

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        options = dict(options) if options else {}
        mask = options.get("reset_mask")
        idx = list(range(self.num_envs)) if mask is None else [int(i) for i in np.flatnonzero(mask)]
        self.slots.cut(idx)  # episodes cut short: their tasks go back to the queue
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
        ended = [int(i) for i in np.flatnonzero(mask)]
        for i in ended:
            self.slots.end(i, int(info[DONE_KEY][i]), float(info[RETURN_KEY][i]),
                           int(info[LENGTH_KEY][i]))
        return ended

    def _read_starts(self, info: dict[str, Any], indices: Iterable[int]) -> None:
        if TICKET_KEY not in info:
            raise InputDataError(
                "info must hold 'pdts_ticket' for every sub-env: wrap each sub-env in "
                "TaskSlotWrapper"
            )
        mask = info.get("_" + TICKET_KEY, np.ones(self.num_envs, dtype=bool))
        for i in indices:
            if mask[i]:
                self.slots.start(i, int(info[TICKET_KEY][i]))
