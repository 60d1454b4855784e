"""4-DoF ErgoReacher-style arm with per-joint servo limits as the task (`pdts/ErgoReacherDR-v0`).

Stands in for the paper's `ErgoReacher4DOFRandomizedEasy-v0` (gym-ergojr on PyBullet, which cannot
be installed here) on the official `mujoco` bindings; the model is `assets/ergo_reacher4dof.xml`.

- Task (8-d, physical units): `max_force_1..4` in [0.1, 2.0] N m, the servo force limit of each
  joint (= multiplier x the reference force 1.0 N m; the authors' "joint{i}gain", PyBullet's
  POSITION_CONTROL `force`), then `max_velocity_1..4` in [2, 20] rad/s (the authors'
  "joint{i}maxtorque", PyBullet's `maxVelocity`). Default: force 1.0 and max velocity 18 on every
  joint, the reference env; the paper's hard env is force 0.1, max velocity 2.
- Control (position control, like PyBullet POSITION_CONTROL): the action a in [-1, 1]^4 sets the
  target angles `a * pi/2`. At every physics substep the env computes the servo's desired velocity
  `clip(kp (target - q), -v_max_i, v_max_i)` (kp = 30 /s) and a MuJoCo velocity actuator tracks it
  with force `kv (v_des - qdot)` (kv = 0.5 N m s/rad), clipped to `+-max_force_i` through
  `model.actuator_forcerange` (written at reset). MuJoCo timestep 0.005 s (implicitfast),
  frame_skip 8 (dt = 0.04 s), horizon 100 (TimeLimit); episodes never terminate (the authors
  force done=False).
- Differences from gym-ergojr: our own link lengths (0.06, 0.055, 0.055, 0.05 m from a shoulder at
  0.05 m height), masses (0.04, 0.04, 0.03, 0.02 kg) and servo gains instead of the Ergo Jr
  URDF and PyBullet's constraint-based motor; the arm moves in the vertical y-z plane under
  gravity (so a weak joint 1 sags) with contacts disabled (no self-collision, no floor); PyBullet
  applies its limits as a velocity constraint with a maximum impulse, ours as a force-limited
  velocity servo, so the exact trajectories differ while both identifiers keep their meaning
  (motor strength, motor speed).
- Observation (10-d, float64): joint angles / (pi/2) (4), joint velocities / 20 rad/s (4), goal
  (y, z) relative to the shoulder / 0.22 m (the arm's reach) (2).
- Goal: uniform (by area) on the half-annulus above the shoulder in the arm's plane, radius in
  [0.06, 0.20] m, polar angle in [-90, 90] deg from vertical (all reachable inside the +-pi/2
  target range), drawn from the env's `np_random`.
- Reward: `-||tip - goal||` (m), or `+1` when closer than 0.016 m (as gym-ergojr). info holds
  `goal_dist` and `is_success` (SB3's key; read at the episode's last step): the tip within that
  same 0.016 m of the goal after the step.
- Reset: joint angles U(-0.05, 0.05) rad, at rest.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

from pdts.envs._mujoco import RENDER_MODES, MujocoTaskEnv
from pdts.spaces import Box

N_JOINTS = 4
REFERENCE_FORCE = 1.0  # N m
ACTION_SCALE = np.pi / 2  # rad per unit action
KP = 30.0  # 1/s, position gain of the servo's desired velocity
VEL_OBS_SCALE = 20.0  # rad/s
REACH = 0.22  # m, sum of the link lengths
GOAL_R_MIN, GOAL_R_MAX = 0.06, 0.20
SUCCESS_DIST = 0.016


class ErgoReacherDR(MujocoTaskEnv):
    """4-DoF position-controlled reacher; task = 4 force limits + 4 velocity limits."""

    metadata = {"render_modes": RENDER_MODES, "render_fps": 25}
    task_space = Box(
        [0.1 * REFERENCE_FORCE] * N_JOINTS + [2.0] * N_JOINTS,
        [2.0 * REFERENCE_FORCE] * N_JOINTS + [20.0] * N_JOINTS,
        names=[f"max_force_{i}" for i in range(1, N_JOINTS + 1)]
        + [f"max_velocity_{i}" for i in range(1, N_JOINTS + 1)],
    )
    DEFAULT_TASK = (REFERENCE_FORCE,) * N_JOINTS + (18.0,) * N_JOINTS
    ASSET = "ergo_reacher4dof.xml"
    FRAME_SKIP = 8
    OBS_DIM = 10
    CAMERA = {"distance": 0.8, "lookat": np.array([0.0, 0.0, 0.12]), "azimuth": 0.0,
              "elevation": 0.0}

    def __init__(self, render_mode: str | None = None, width: int = 480, height: int = 480):
        super().__init__(render_mode=render_mode, width=width, height=height)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(N_JOINTS,), dtype=np.float32)
        model = self.model
        if model.nq != N_JOINTS or model.nu != N_JOINTS:  # pragma: no cover - asset sanity
            raise RuntimeError(f"{self.ASSET} must have {N_JOINTS} joints and actuators")
        self._tip_site = model.site("tip").id
        self._goal_mocap = model.body_mocapid[model.body("goal").id]
        self._shoulder = model.body("link1").pos.copy()
        self._goal = self._shoulder + np.array([0.0, 0.0, 0.15])
        self._vmax = np.full(N_JOINTS, 18.0)
        self._init_task()

    # --- task -------------------------------------------------------------------------------
    def _apply_task(self, task: np.ndarray) -> None:
        force = task[:N_JOINTS]
        self.model.actuator_forcerange[:, 0] = -force
        self.model.actuator_forcerange[:, 1] = force
        self._vmax = task[N_JOINTS:].copy()

    @property
    def max_force(self) -> np.ndarray:
        """Per-joint servo force limits (N m) of the current episode."""
        return self.task[:N_JOINTS]

    @property
    def max_velocity(self) -> np.ndarray:
        """Per-joint servo velocity limits (rad/s) of the current episode."""
        return self.task[N_JOINTS:]

    # --- gymnasium API ----------------------------------------------------------------------
    def _get_reset_info(self) -> dict[str, Any]:
        return {"goal_dist": self._goal_dist(), **self._task_info()}

    def reset_model(self) -> np.ndarray:
        rng = self.np_random
        qpos = self.init_qpos + rng.uniform(-0.05, 0.05, size=N_JOINTS)
        qvel = np.zeros_like(self.init_qvel)
        radius = np.sqrt(rng.uniform(GOAL_R_MIN**2, GOAL_R_MAX**2))
        angle = rng.uniform(-np.pi / 2, np.pi / 2)
        offset = np.array([0.0, radius * np.sin(angle), radius * np.cos(angle)])
        self._goal = self._shoulder + offset
        self.data.mocap_pos[self._goal_mocap] = self._goal
        self.set_state(qpos, qvel)
        return self._get_obs()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (N_JOINTS,):
            raise ValueError(f"`action` must have shape ({N_JOINTS},); got {action.shape}")
        target = np.clip(action, -1.0, 1.0) * ACTION_SCALE
        model, data = self.model, self.data
        vmax, neg_vmax = self._vmax, -self._vmax
        qpos, ctrl = data.qpos, data.ctrl
        for _ in range(self.frame_skip):
            ctrl[:] = np.clip(KP * (target - qpos), neg_vmax, vmax)
            mujoco.mj_step(model, data)
        dist = self._goal_dist()
        success = dist < SUCCESS_DIST
        reward = 1.0 if success else -dist
        info = self._step_info(goal_dist=dist, is_success=success)
        return self._get_obs(), reward, False, False, info

    # --- helpers ----------------------------------------------------------------------------
    @property
    def tip(self) -> np.ndarray:
        """Current fingertip position (world frame, m)."""
        return self.data.site_xpos[self._tip_site].copy()

    def _goal_dist(self) -> float:
        return float(np.linalg.norm(self.data.site_xpos[self._tip_site] - self._goal))

    def _get_obs(self) -> np.ndarray:
        data = self.data
        goal_rel = (self._goal[1:] - self._shoulder[1:]) / REACH
        return np.concatenate([
            data.qpos / ACTION_SCALE,
            data.qvel / VEL_OBS_SCALE,
            goal_rel,
        ])
