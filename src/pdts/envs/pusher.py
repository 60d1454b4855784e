"""Planar 3-DoF pusher with the puck's joint friction and damping as the task (`pdts/PusherDR-v0`).

Stands in for the paper's `Pusher3DOFRandomized-v0` (active-domainrand, mujoco-py) on the official
`mujoco` bindings; the model is `assets/pusher3dof.xml`.

- Task (2-d, physical units): `[puck_frictionloss in [0.004, 0.01], puck_damping in [0.01, 0.025]]`,
  written into `model.dof_frictionloss` / `model.dof_damping` of BOTH puck slide joints
  (`obj_slidex`, `obj_slidey`) at reset (no XML rebuild, unlike the original). Default
  (0.01, 0.025), the reference values; the paper's hard env is multipliers [0.4, 0.5] of these.
- Physics: zero gravity, the puck (0.04 kg) slides on two slide joints and does not touch the
  table, so the task terms are the only forces that stop it once the arm has pushed it. The arm
  has links of 0.5, 0.5 and 0.55 m (theirs 0.4 m each, so the puck reached the far goals only by
  sliding; ours can push it onto every goal) with hinges about z (damping 1, armature 0.04, as
  theirs), a lighter build (density 100 vs 300, so a strike sends the puck sliding) and a
  U-shaped paddle.
  MuJoCo timestep 0.01 s, frame_skip 5 (dt = 0.05 s), horizon 100 (TimeLimit).
- Action (3-d, [-1, 1]): joint torques in N m (motor gear 1). The authors fed TD3's +-1 output
  into motors with ctrlrange +-3, so +-1 N m is also what their agent applied.
- Observation (12-d, float64): arm joint angles (3), arm joint velocities (3), fingertip xy (the
  paddle centre; the authors used the wrist body's position), puck xy, goal xy. World frame, base
  at the origin. With `observe_puck_velocity=True` (`pdts/PusherDR-vel-v0`; not the authors'
  observation) the puck's xy velocity follows (14-d): the puck slides once struck, and without
  its velocity the observation does not say where it will stop.
- Reward: `-0.1 ||a||^2 - ||puck_xy - goal_xy|| - reward_near_weight * ||puck_xy - tip_xy||`, the
  distances measured BEFORE the physics step, as in the authors' code (so a step's reward does not
  see the step's own push). The penalty uses the action as passed (the physics clamps it to
  [-1, 1]). `reward_near_weight` is 0 in `pdts/PusherDR-v0` (the authors' reward, which has no
  arm-to-puck term, so the critic learns only from steps where the puck moves) and 0.5 in
  `pdts/PusherDR-near-v0` (gymnasium's Pusher-v5 weight on the same term; not the authors' task).
  Never terminates; info also holds `goal_dist` (puck-goal) and `arm_dist` (puck-fingertip), both
  pre-step.
- Success (`info["is_success"]`, SB3's key; read at the episode's last step): the puck's centre
  lies on the goal disc (within its radius, 0.15 m, taken from the model) AFTER the step. The
  reward does not use it.
- Reset: arm angles = initial pose + U(-0.1, 0.1) rad, at rest; puck ~ U([0.4, -1.0], [1.2, -0.5]),
  goal ~ U([0.8, -1.2], [1.2, -0.8]) with ||puck - goal|| > 0.45 (the authors' ranges, drawn from
  the env's own `np_random`; theirs used the global `np.random`); a puck that would start in
  contact with the arm is redrawn (about 1 reset in 100).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium.utils import EzPickle

from pdts.envs._mujoco import RENDER_MODES, MujocoTaskEnv
from pdts.spaces import Box

PUCK_LOW = np.array([0.4, -1.0])
PUCK_HIGH = np.array([1.2, -0.5])
GOAL_LOW = np.array([0.8, -1.2])
GOAL_HIGH = np.array([1.2, -0.8])
MIN_PUCK_GOAL_DIST = 0.45
GOAL_Z = -0.14


class PusherDR(MujocoTaskEnv):
    """3-DoF planar pusher; task `[puck_frictionloss, puck_damping]` (see the module docstring)."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 20}
    task_space = Box([0.004, 0.01], [0.01, 0.025], names=["puck_frictionloss", "puck_damping"])
    DEFAULT_TASK = (0.01, 0.025)
    ASSET = "pusher3dof.xml"
    FRAME_SKIP = 5
    OBS_DIM = 12
    CAMERA = {"distance": 3.0, "lookat": np.array([0.6, -0.5, 0.0]), "elevation": -90.0}

    def __init__(self, render_mode: str | None = None, width: int = 480, height: int = 480,
                 reward_near_weight: float = 0.0, observe_puck_velocity: bool = False):
        try:
            weight = float(reward_near_weight)
        except (TypeError, ValueError):
            weight = float("nan")  # reported below, with the value received
        if not (np.isfinite(weight) and weight >= 0.0):
            raise ValueError(
                f"`reward_near_weight` must be a finite number >= 0; got {reward_near_weight!r}"
            )
        if not isinstance(observe_puck_velocity, (bool, np.bool_)):
            raise TypeError(f"`observe_puck_velocity` must be a bool; got "
                            f"{observe_puck_velocity!r}")
        self._observe_velocity = bool(observe_puck_velocity)
        super().__init__(render_mode=render_mode, width=width, height=height,
                         obs_dim=self.OBS_DIM + 2 * self._observe_velocity)
        # the base recorded only its own arguments; pickled copies (SubprocVecEnv) need these
        EzPickle.__init__(self, render_mode=render_mode, width=width, height=height,
                          reward_near_weight=weight,
                          observe_puck_velocity=self._observe_velocity)
        self._near_weight = weight
        model = self.model
        arm, puck = ("shoulder", "elbow", "wrist"), ("obj_slidex", "obj_slidey")
        self._arm_qpos = np.array([model.joint(n).qposadr[0] for n in arm])
        self._arm_dof = np.array([model.joint(n).dofadr[0] for n in arm])
        self._puck_qpos = np.array([model.joint(n).qposadr[0] for n in puck])
        self._puck_dof = np.array([model.joint(n).dofadr[0] for n in puck])
        self._tip_site = model.site("fingertip").id
        self._puck_geom = model.geom("puck_geom").id
        self._goal_mocap = model.body_mocapid[model.body("goal").id]
        self._goal_radius = float(model.geom("goal_geom").size[0])
        self._goal = np.array([1.0, -1.0])
        self._init_task()

    # --- task -------------------------------------------------------------------------------
    def _apply_task(self, task: np.ndarray) -> None:
        self.model.dof_frictionloss[self._puck_dof] = task[0]
        self.model.dof_damping[self._puck_dof] = task[1]

    # --- gymnasium API ----------------------------------------------------------------------
    def reset_model(self) -> np.ndarray:
        rng = self.np_random
        qpos = self.init_qpos.copy()
        qvel = np.zeros_like(self.init_qvel)
        qpos[self._arm_qpos] += rng.uniform(-0.1, 0.1, size=3)
        while True:
            puck = rng.uniform(PUCK_LOW, PUCK_HIGH)
            goal = rng.uniform(GOAL_LOW, GOAL_HIGH)
            if np.linalg.norm(puck - goal) <= MIN_PUCK_GOAL_DIST:
                continue
            qpos[self._puck_qpos] = puck
            self.set_state(qpos, qvel)  # runs mj_forward, so contacts are up to date
            if not self._puck_touches_arm():
                break
        self._goal = goal
        self.data.mocap_pos[self._goal_mocap] = [goal[0], goal[1], GOAL_Z]
        mujoco.mj_forward(self.model, self.data)
        return self._get_obs()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (3,):
            raise ValueError(f"`action` must have shape (3,); got {action.shape}")
        puck = self.data.qpos[self._puck_qpos]
        goal_dist = float(np.linalg.norm(puck - self._goal))
        arm_dist = float(np.linalg.norm(puck - self.data.site_xpos[self._tip_site, :2]))
        reward = -0.1 * float(np.dot(action, action)) - goal_dist - self._near_weight * arm_dist

        self.data.ctrl[:] = action
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        on_goal = float(np.linalg.norm(self.data.qpos[self._puck_qpos] - self._goal))
        info = self._step_info(goal_dist=goal_dist, arm_dist=arm_dist,
                               is_success=on_goal < self._goal_radius)
        return self._get_obs(), reward, False, False, info

    # --- helpers ----------------------------------------------------------------------------
    @property
    def reward_near_weight(self) -> float:
        """Weight of the pre-step puck-fingertip distance in the reward (0: the authors' reward)."""
        return self._near_weight

    @property
    def goal_radius(self) -> float:
        """Radius of the goal disc (m): the puck is on the goal when its centre is this close."""
        return self._goal_radius

    @property
    def puck_xy(self) -> np.ndarray:
        """Current puck xy."""
        return self.data.qpos[self._puck_qpos].copy()

    def _puck_touches_arm(self) -> bool:
        if self.data.ncon == 0:
            return False
        geom1 = self.data.contact.geom1[: self.data.ncon]
        geom2 = self.data.contact.geom2[: self.data.ncon]
        return bool(np.any((geom1 == self._puck_geom) | (geom2 == self._puck_geom)))

    def _get_obs(self) -> np.ndarray:
        data = self.data
        parts = [
            data.qpos[self._arm_qpos],
            data.qvel[self._arm_dof],
            data.site_xpos[self._tip_site, :2],
            data.qpos[self._puck_qpos],
            self._goal,
        ]
        if self._observe_velocity:
            parts.append(data.qvel[self._puck_dof])
        return np.concatenate(parts)
