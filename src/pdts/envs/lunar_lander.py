"""Continuous LunarLander with the main engine power as a 1-d task (`pdts/LunarLanderDR-v0`).

The paper's `LunarLanderRandomized-v0` randomises the main engine power in [4, 20] around the
reference 13.0 (gym's constant); the hard env is 4.0 and the out-of-distribution test sweeps
1, 2, ..., 23. Everything else is gymnasium's `LunarLander(continuous=True)`: observation 8-d,
action 2-d in [-1, 1], reward and termination unchanged, TimeLimit 1000 steps.

How the power becomes a per-env setting: gymnasium reads `MAIN_ENGINE_POWER` and
`SIDE_ENGINE_POWER` as module globals inside `LunarLander.step`. Each env re-binds the *same*
code object of `LunarLander.step` to a private copy of the module namespace in which it writes its
own powers, so gymnasium's step runs unchanged, nothing global is mutated, and envs in one process
(or in several threads) never see each other's values. The copy is taken at construction, so a
later monkeypatch of other `gymnasium.envs.box2d.lunar_lander` globals is not seen by the env.

Side engine: gym uses 0.6; the authors' env used 6.0 (registered as
`pdts/LunarLanderDR-authors-v0`). The side engine power is not part of the task.
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np
from gymnasium.envs.box2d import lunar_lander as _gym_lunar
from gymnasium.utils import EzPickle

from pdts.envs._task import TaskConditionedEnv
from pdts.errors import InputDataError
from pdts.spaces import Box

_POWER_GLOBALS = ("MAIN_ENGINE_POWER", "SIDE_ENGINE_POWER")


class LunarLanderDR(TaskConditionedEnv, _gym_lunar.LunarLander):
    """Continuous LunarLander whose task is `[main_engine_power]`.

    Args:
        render_mode: passed to gymnasium's LunarLander.
        side_engine_power: side engine impulse multiplier (gym 0.6; the authors used 6.0).
        task_low, task_high: bounds of this env's `task_space` (default [4, 20], the training
            range); use e.g. `task_low=1.0, task_high=23.0` for the out-of-distribution test.
        gravity, enable_wind, wind_power, turbulence_power: as in gymnasium.

    The default task is the reference main engine power 13.0 (it must lie in the bounds).
    """

    task_space = Box([4.0], [20.0], names=["main_engine_power"])
    DEFAULT_TASK = (13.0,)

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        side_engine_power: float = 0.6,
        task_low: float = 4.0,
        task_high: float = 20.0,
        gravity: float = -10.0,
        enable_wind: bool = False,
        wind_power: float = 15.0,
        turbulence_power: float = 1.5,
    ) -> None:
        super().__init__(
            render_mode=render_mode,
            continuous=True,
            gravity=gravity,
            enable_wind=enable_wind,
            wind_power=wind_power,
            turbulence_power=turbulence_power,
        )
        EzPickle.__init__(
            self,
            render_mode,
            side_engine_power=side_engine_power,
            task_low=task_low,
            task_high=task_high,
            gravity=gravity,
            enable_wind=enable_wind,
            wind_power=wind_power,
            turbulence_power=turbulence_power,
        )
        side = float(side_engine_power)
        if not np.isfinite(side) or side < 0:
            raise InputDataError(
                f"`side_engine_power` must be a finite number >= 0; got {side_engine_power!r}"
            )
        space = Box([task_low], [task_high], names=["main_engine_power"])
        if not space.contains(np.asarray([self.DEFAULT_TASK]))[0]:
            raise InputDataError(
                f"`task_low`..`task_high` must contain the default main engine power "
                f"{self.DEFAULT_TASK[0]}; got [{task_low}, {task_high}]"
            )
        self.task_space = space
        self.side_engine_power = side

        gym_step = _gym_lunar.LunarLander.step
        missing = [g for g in _POWER_GLOBALS if g not in gym_step.__code__.co_names]
        if missing or gym_step.__code__.co_freevars:
            raise RuntimeError(  # pragma: no cover - guards against a gymnasium refactor
                "this gymnasium version's LunarLander.step no longer reads "
                f"{', '.join(_POWER_GLOBALS)} as module globals; pdts.envs.LunarLanderDR needs "
                "updating"
            )
        self._step_globals: dict[str, Any] = dict(vars(_gym_lunar))
        self._step_globals["SIDE_ENGINE_POWER"] = side
        self._gym_step = types.FunctionType(
            gym_step.__code__, self._step_globals, gym_step.__name__, gym_step.__defaults__
        )
        self._init_task()

    @property
    def main_engine_power(self) -> float:
        """The main engine power used by the current episode."""
        return float(self.task[0])

    def _apply_task(self, task: np.ndarray) -> None:
        self._step_globals["MAIN_ENGINE_POWER"] = float(task[0])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self._begin_reset(options)
        obs, info = super().reset(seed=seed, options=options)
        info = dict(info)
        info.update(self._task_info())
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self._gym_step(self, action)
        info = dict(info)
        info.update(self._task_info())
        return obs, reward, terminated, truncated, info
