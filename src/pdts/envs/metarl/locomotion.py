"""Velocity-tracking locomotion families: HalfCheetah and Walker2d, optionally with a mass scale.

Rewards and termination follow the authors' Meta-RL envs (MPTS `MetaRL/`, after
pytorch-maml-rl); physics and observations are Gymnasium's v5 models:

- task: target velocity `v* in [0, 2]` (m/s), or `[m_scale in [0.75, 1.25], v* in [0, 2]]` for
  the `MassVel` families (the authors' dict order); `m_scale` multiplies the mass of every body
  (inertias are left as compiled, as in the authors' code).
- reward: `-|v - v*| - 0.05 ||a||^2`, plus an alive bonus of 1 for Walker2d, where
  `v = (x_after - x_before) / dt` of the root; the task part is `-|v - v*|`.
- termination: never (Walker2d's health check is off, as the authors'); episodes end at the
  200-step horizon (TimeLimit).
- observation: v5's `qpos[1:]` and `qvel` (Walker2d clips `qvel` to +-10): 17 values each.
  The authors' (gym 0.10) envs appended the torso's centre of mass (3 values, its x growing
  without bound along the run): not done here.
- reset: v5's noise (HalfCheetah: `qpos + U(-0.1, 0.1)`, `qvel + 0.1 N(0, 1)`; Walker2d:
  `U(-5e-3, 5e-3)` on both).
"""

from __future__ import annotations

from typing import ClassVar

import mujoco
import numpy as np

from pdts.envs.metarl._family import TaskFamily
from pdts.spaces import Box

VELOCITY = (0.0, 2.0)
MASS_SCALE = (0.75, 1.25)
CTRL_COST = 0.05


class _Locomotion(TaskFamily):
    HORIZON = 200
    OBS_DIM = 17
    ALIVE_BONUS: ClassVar[float] = 0.0
    CLIP_QVEL: ClassVar[float | None] = None

    def apply_task(self, model: mujoco.MjModel, task: np.ndarray) -> None:
        if self.has_mass:
            model.body_mass[:] = self.base_mass * float(task[0])

    def _noise(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def initial_state(self, task, rng):
        dq, dv = self._noise(rng)
        return self.init_qpos + dq, self.init_qvel + dv

    def observe(self, state, tasks):
        qvel = state[:, self.nq:]
        if self.CLIP_QVEL is not None:
            qvel = np.clip(qvel, -self.CLIP_QVEL, self.CLIP_QVEL)
        return np.concatenate((state[:, 1:self.nq], qvel), axis=1)

    def reward(self, before, after, actions, tasks):
        velocity = (after[:, 0] - before[:, 0]) / self.dt
        task_reward = -np.abs(velocity - tasks[:, -1])
        reward = task_reward - CTRL_COST * np.einsum("ma,ma->m", actions, actions) \
            + self.ALIVE_BONUS
        return reward, task_reward, np.zeros(len(reward), dtype=bool)


class HalfCheetahVelFamily(_Locomotion):
    XML = "half_cheetah.xml"
    FRAME_SKIP = 5
    task_space = Box([VELOCITY[0]], [VELOCITY[1]], names=["velocity"])
    DEFAULT_TASK = (1.0,)

    def _noise(self, rng):
        return (rng.uniform(-0.1, 0.1, size=self.model.nq),
                0.1 * rng.standard_normal(self.model.nv))


class HalfCheetahMassVelFamily(HalfCheetahVelFamily):
    task_space = Box([MASS_SCALE[0], VELOCITY[0]], [MASS_SCALE[1], VELOCITY[1]],
                     names=["m_scale", "velocity"])
    DEFAULT_TASK = (1.0, 1.0)
    has_mass = True


class Walker2dVelFamily(_Locomotion):
    XML = "walker2d_v5.xml"
    FRAME_SKIP = 4
    ALIVE_BONUS = 1.0
    CLIP_QVEL = 10.0
    task_space = Box([VELOCITY[0]], [VELOCITY[1]], names=["velocity"])
    DEFAULT_TASK = (1.0,)

    def _noise(self, rng):
        return (rng.uniform(-5e-3, 5e-3, size=self.model.nq),
                rng.uniform(-5e-3, 5e-3, size=self.model.nv))


class Walker2dMassVelFamily(Walker2dVelFamily):
    task_space = Box([MASS_SCALE[0], VELOCITY[0]], [MASS_SCALE[1], VELOCITY[1]],
                     names=["m_scale", "velocity"])
    DEFAULT_TASK = (1.0, 1.0)
    has_mass = True
