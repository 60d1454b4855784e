"""How many gradient steps an off-policy learner owes when transitions enter its buffer late.

SB3 makes `gradient_steps` updates after every rollout of `train_freq` steps on `n_envs` envs, i.e.
`gradient_steps / (train_freq * n_envs)` updates per collected transition. With DRM a batch's kept
episodes enter the replay buffer only when the batch is judged, in bursts, and the rest never
does; this schedule makes the updates follow the transitions that *entered* training instead:
none before `learning_starts` transitions are stored, then `rate` updates per entered transition,
fractions carried over between rollouts (the authors' DRM block trains the same way). When every
transition enters at once this is exactly SB3's own schedule.

Pure arithmetic, no SB3 import: the callback (`pdts.integrations.sb3.callback`) feeds it counts.
"""

from __future__ import annotations

import math
from typing import Any

from pdts.errors import InputDataError

__all__ = ["UpdateSchedule"]


class UpdateSchedule:
    """Gradient steps owed per training phase.

    Args:
        learning_starts: no gradient step while fewer transitions are stored (None: set by
            `configure`, from the model's own `learning_starts`).
        updates_per_transition: gradient steps per entered transition (None: derived from the
            model's `gradient_steps`, `train_freq` and `n_envs` in `configure`).
    """

    def __init__(self, learning_starts: int | None = None,
                 updates_per_transition: float | None = None) -> None:
        if learning_starts is not None and (isinstance(learning_starts, bool) or int(
                learning_starts) != learning_starts or learning_starts < 0):
            raise InputDataError(f"`learning_starts` must be an integer >= 0; got "
                                 f"{learning_starts!r}")
        if updates_per_transition is not None and not updates_per_transition >= 0:
            raise InputDataError(f"`updates_per_transition` must be >= 0; got "
                                 f"{updates_per_transition!r}")
        self.learning_starts = learning_starts
        self.updates_per_transition = updates_per_transition
        self.base_gradient_steps: int | None = None  # the model's own setting
        self.steps_per_rollout: int | None = None  # transitions per SB3 rollout (None: episodes)
        self.owed = 0.0
        self.last_committed = 0

    def configure(self, *, gradient_steps: int, learning_starts: int,
                  steps_per_rollout: int | None) -> None:
        """Take the model's own settings; the first call's `gradient_steps` is kept (later
        calls may see a value the callback set)."""
        if self.base_gradient_steps is None:
            self.base_gradient_steps = int(gradient_steps)
        if self.learning_starts is None:
            self.learning_starts = int(learning_starts)
        self.steps_per_rollout = None if steps_per_rollout is None else int(steps_per_rollout)

    def due(self, committed: int, stored: int) -> int:
        """Gradient steps for this phase, given `committed` transitions ever entered and
        `stored` transitions in the buffer now."""
        new = int(committed) - self.last_committed
        self.last_committed = int(committed)
        if stored < (self.learning_starts or 0) or stored == 0:
            return 0
        rate = self.updates_per_transition
        if rate is None:
            base = int(self.base_gradient_steps or 0)
            if base < 0:  # SB3's -1: as many updates as transitions
                rate = 1.0
            elif self.steps_per_rollout is None:  # episode-based train_freq: SB3's own schedule
                return base
            else:
                rate = base / self.steps_per_rollout
        self.owed += new * rate
        steps = math.floor(self.owed + 1e-9)
        self.owed -= steps
        return steps

    def state_dict(self) -> dict[str, Any]:
        return {"owed": self.owed, "last_committed": self.last_committed,
                "base_gradient_steps": self.base_gradient_steps,
                "learning_starts": self.learning_starts}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.owed = float(state["owed"])
        self.last_committed = int(state["last_committed"])
        if state.get("base_gradient_steps") is not None:
            self.base_gradient_steps = int(state["base_gradient_steps"])
        self.learning_starts = state.get("learning_starts", self.learning_starts)
