"""A Meta-RL task family: the physics and task logic of one env, vectorised over many states.

The same family object drives both the Gymnasium env (`pdts.envs.metarl.env.MetaRLEnv`, one
model and data) and the batched sampler (`pdts.metarl.rollout`, one model per task and one data
per trajectory), so the env a user checks with `check_env` is exactly the one MAML-TRPO trains on.

The split keeps Python work per MuJoCo step to a minimum: a family `read`s what it needs of a
`MjData` into one row of a state array `S (M, state_dim)` (the batched sampler reads all rows
at once from a `mujoco.batch.Batch`, `read_batch`); `observe` and `reward` then work on all `M`
rows at once with NumPy.

A family never owns the model it acts on: `apply_task`, `reset`, `read` take the model and data.
Masses are scaled from the family's own copy of the compiled masses, so applying a task twice
(or after another task) gives the same model.
"""

from __future__ import annotations

import copy
import os
import re
from abc import ABC, abstractmethod
from typing import ClassVar

import mujoco
import numpy as np

from pdts.spaces import Box

GYM_ASSETS = os.path.join(
    os.path.dirname(os.path.abspath(__import__("gymnasium.envs.mujoco").envs.mujoco.__file__)),
    "assets")


class TaskFamily(ABC):
    """Physics + reward of one Meta-RL env family (see the module docstring).

    Class attributes:
        XML: model file in Gymnasium's asset folder (the v5 models).
        FRAME_SKIP: MuJoCo steps per env step.
        HORIZON: episode length (steps).
        OBS_DIM: observation size.
        task_space: the task prior's support (a `pdts.spaces.Box`).
        DEFAULT_TASK: the task before any is given.
        has_mass: whether the task changes the model (then each task needs its own model).
        BATCH_FIELDS: the `MjData` fields `read_batch` needs.
    """

    XML: ClassVar[str]
    FRAME_SKIP: ClassVar[int]
    HORIZON: ClassVar[int]
    OBS_DIM: ClassVar[int]
    task_space: ClassVar[Box]
    DEFAULT_TASK: ClassVar[tuple[float, ...]]
    has_mass: ClassVar[bool] = False
    BATCH_FIELDS: ClassVar[tuple[str, ...]] = ("qpos", "qvel")

    def __init__(self) -> None:
        self.model = load_model(os.path.join(GYM_ASSETS, self.XML))
        self.base_mass = self.model.body_mass.copy()
        self.init_qpos = self.model.qpos0.copy()
        self.init_qvel = np.zeros(self.model.nv)
        self.act_dim = self.model.nu
        self.nq, self.nv = self.model.nq, self.model.nv
        self.dt = self.model.opt.timestep * self.FRAME_SKIP

    @property
    def state_dim(self) -> int:
        """Columns of a state row (`read`)."""
        return self.nq + self.nv

    def new_model(self) -> mujoco.MjModel:
        """A fresh copy of the compiled model (to hold one task's physics)."""
        return copy.deepcopy(self.model)

    def apply_task(self, model: mujoco.MjModel, task: np.ndarray) -> None:
        """Write the task's physical parameters into `model` (default: none)."""

    @abstractmethod
    def initial_state(self, task: np.ndarray, rng: np.random.Generator
                      ) -> tuple[np.ndarray, np.ndarray]:
        """`(qpos, qvel)` at the start of an episode of `task` (noise from `rng`)."""

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, task: np.ndarray,
              rng: np.random.Generator) -> None:
        """Set the initial state of an episode on one model and data."""
        mujoco.mj_resetData(model, data)
        set_state(model, data, *self.initial_state(task, rng))

    def state_views(self, data: mujoco.MjData) -> list[np.ndarray]:
        """Views into `data` whose concatenation is a state row (`read`): `qpos`, `qvel`."""
        return [data.qpos, data.qvel]

    def read(self, data: mujoco.MjData, out: np.ndarray) -> None:
        """Copy what `observe` and `reward` need into the row `out (state_dim,)`."""
        np.concatenate(self.state_views(data), out=out)

    def read_batch(self, fields: dict[str, np.ndarray], out: np.ndarray) -> None:
        """`read` for every simulation of a `mujoco.batch.Batch` at once: `fields` are its
        bound `(M, ...)` arrays of `BATCH_FIELDS`, `out` is `(M, state_dim)`."""
        out[:, :self.nq] = fields["qpos"]
        out[:, self.nq:self.nq + self.nv] = fields["qvel"]

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, action: np.ndarray) -> None:
        """Apply `action` (already clipped to [-1, 1]) and advance one env step. The batched
        sampler does the same for all trajectories at once (controls, then `FRAME_SKIP`
        `mj_step`s in `mujoco.batch`), so a family must not change this."""
        data.ctrl[:] = action
        mujoco.mj_step(model, data, nstep=self.FRAME_SKIP)

    @abstractmethod
    def observe(self, state: np.ndarray, tasks: np.ndarray) -> np.ndarray:
        """Observations `(M, OBS_DIM)` of states `(M, state_dim)` under tasks `(M, d)`."""

    @abstractmethod
    def reward(self, before: np.ndarray, after: np.ndarray, actions: np.ndarray,
               tasks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rewards of the steps `before -> after` (states `(M, state_dim)`) with the clipped
        `actions (M, a)`: `(reward, task_reward, terminated)`, each `(M,)`.

        `task_reward` is the task part of the reward (the authors' risk label uses the last
        step's: `-|v - v*|` or `-||tip - goal||`).
        """


def load_model(path: str) -> mujoco.MjModel:
    """Compile a model file; `settotalmass` is applied after compiling instead of by the compiler.

    MuJoCo >= 3.3 deprecates the compiler attribute and writes the warning to MUJOCO_LOG.TXT in
    the working directory on every load; `mj_setTotalmass` + `mj_setConst` give the same masses
    and inertias (checked to 0.0 on v5's half_cheetah.xml).
    """
    with open(path) as handle:
        text = handle.read()
    found = re.search(r'\ssettotalmass="([^"]+)"', text)
    if found is None:
        return mujoco.MjModel.from_xml_path(path)
    model = mujoco.MjModel.from_xml_string(text.replace(found.group(0), ""))
    mujoco.mj_setTotalmass(model, float(found.group(1)))
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def set_state(model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray,
              qvel: np.ndarray) -> None:
    """Gymnasium's `MujocoEnv.set_state` on a bare model/data."""
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    if model.na == 0:
        data.act[:] = None
    mujoco.mj_forward(model, data)
