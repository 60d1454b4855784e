"""The MuJoCo base of the pdts DR envs (`PusherDR`, `ErgoReacherDR`): what they share.

A subclass names its model file in `assets/` (`ASSET`), its `FRAME_SKIP`, `OBS_DIM`, camera
(`CAMERA`) and `render_fps` (gymnasium checks it equals 1 / dt), sets `self._goal` in
`reset_model`, and builds each step's `info` with `self._step_info(...)`. The base runs the task
contract at reset, reports the task in every `info`, renders "human" frames after each step, and
turns a rendering failure into an error that names the missing OpenGL backend.
"""

from __future__ import annotations

import os
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv
from gymnasium.utils import EzPickle

from pdts.envs._task import TaskConditionedEnv

ASSETS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets")
RENDER_MODES = ["human", "rgb_array", "depth_array", "rgbd_tuple"]


class MujocoTaskEnv(TaskConditionedEnv, MujocoEnv, EzPickle):
    """A task-conditioned MuJoCo env with a goal (see the module docstring)."""

    ASSET: ClassVar[str]
    FRAME_SKIP: ClassVar[int]
    OBS_DIM: ClassVar[int]
    CAMERA: ClassVar[dict[str, Any]]

    def __init__(self, render_mode: str | None = None, width: int = 480, height: int = 480,
                 obs_dim: int | None = None) -> None:
        EzPickle.__init__(self, render_mode=render_mode, width=width, height=height)
        size = self.OBS_DIM if obs_dim is None else obs_dim  # a variant may observe more
        MujocoEnv.__init__(
            self,
            os.path.join(ASSETS, self.ASSET),
            self.FRAME_SKIP,
            observation_space=spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64),
            render_mode=render_mode,
            width=width,
            height=height,
            default_camera_config=dict(self.CAMERA),
        )

    @property
    def goal(self) -> np.ndarray:
        """Goal position of the current episode (see the env's docstring for its frame)."""
        return self._goal.copy()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        self._begin_reset(options)
        return super().reset(seed=seed, options=options)

    def _get_reset_info(self) -> dict[str, Any]:
        return self._task_info()

    def _step_info(self, **extra: Any) -> dict[str, Any]:
        """End of a step: render a "human" frame; the step's `info` (`extra` and the task)."""
        if self.render_mode == "human":
            self.render()
        return {**extra, **self._task_info()}

    def render(self) -> Any:
        try:
            return super().render()
        except Exception as exc:  # pragma: no cover - depends on the machine's OpenGL
            raise RuntimeError(
                f"{type(self).__name__} could not render with render_mode="
                f"{getattr(self, 'render_mode', None)!r}; MuJoCo rendering needs an OpenGL "
                "backend (e.g. MUJOCO_GL=egl or osmesa)"
            ) from exc
