"""Shared test fixtures: the toy task-conditioned env of the integration tests.

The suite runs on one torch and one BLAS thread: its matrices are small, and spare threads
only spin (a loaded 2-core machine made small factorisations orders of magnitude slower).

`ToyTaskEnv` pays reward = its task at every step, so an episode's return says which task it
really ran (return = task * length), and its episodes have random lengths (1..`max_len`, from
the env's own seeded RNG) so sub-envs fall out of step. Like many user envs it only has a
`set_task` that applies at once. It needs gymnasium; without it the fixtures skip.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from threadpoolctl import threadpool_limits

from pdts.spaces import Box

torch.set_num_threads(1)
threadpool_limits(1)

TOY_SPACE = Box([0.0], [1.0], names=["level"])

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # a core-only install: the fixtures below skip
    gymnasium = None

if gymnasium is not None:

    class ToyTaskEnv(gymnasium.Env):
        """Observation (level, t); reward = level; the episode ends (terminated, or truncated
        with `truncate=True`) after a random number of steps in 1..`max_len`."""

        def __init__(self, max_len: int = 6, truncate: bool = False) -> None:
            self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
            self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
            self.max_len, self.truncate = max_len, truncate
            self.level, self.t, self.length = 0.5, 0, 1
            self.resets = 0

        def set_task(self, task: np.ndarray) -> None:
            self.level = float(task[0])

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.resets += 1
            self.t, self.length = 0, int(self.np_random.integers(1, self.max_len + 1))
            return self._obs(), {}

        def step(self, action):
            self.t += 1
            end = self.t >= self.length
            return self._obs(), self.level, end and not self.truncate, end and self.truncate, {}

        def _obs(self) -> np.ndarray:
            return np.array([self.level, self.t], np.float32)


@pytest.fixture(scope="session")
def toy_space() -> Box:
    return TOY_SPACE


@pytest.fixture(scope="session")
def toy_env_cls():
    """The bare `ToyTaskEnv` class (no task contract: only `set_task`)."""
    pytest.importorskip("gymnasium")
    return ToyTaskEnv


@pytest.fixture(scope="session")
def make_toy(toy_env_cls):
    """`make_toy(max_len=6, truncate=False)`: a `ToyTaskEnv` with the pdts task contract."""
    from pdts.integrations.gymnasium import TaskConditionedWrapper

    def make(max_len: int = 6, truncate: bool = False):
        return TaskConditionedWrapper(toy_env_cls(max_len, truncate), task_space=TOY_SPACE)

    return make
