"""ReacherPos: a 2-link planar arm reaching a goal `(x, y) in [-0.2, 0.2]^2` (the task).

As the authors' `ReacherPos-v0` on Gymnasium's v5 Reacher model:

- reward: `-||fingertip - goal||_2 - ||a||^2`, the distance measured BEFORE the physics step
  (the authors' code and v5 alike; the paper writes L1, the code uses L2); the task part is the
  distance term.
- horizon 50 (TimeLimit); the episode terminates only if the simulated target drifts from the
  goal (the authors' consistency check; the target's slide joints carry no force, so it never
  fires in practice).
- goals in the square's corners (norm up to 0.28) lie beyond the arm's reach (0.21): those are
  the hard tasks.
- observation: v5's 10 values `cos q, sin q, target xy, arm qvel, (fingertip - target)_xy`; old
  gym's 11 had the always-zero z of the last vector too.
- reset: v5's arm noise `U(-0.1, 0.1)` on the angles, `U(-5e-3, 5e-3)` on their velocities.
"""

from __future__ import annotations

import numpy as np

from pdts.envs.metarl._family import TaskFamily
from pdts.spaces import Box

GOAL = 0.2
DRIFT_TOLERANCE = 1e-6


class ReacherPosFamily(TaskFamily):
    XML = "reacher.xml"
    FRAME_SKIP = 2
    HORIZON = 50
    OBS_DIM = 10
    task_space = Box([-GOAL, -GOAL], [GOAL, GOAL], names=["goal_x", "goal_y"])
    DEFAULT_TASK = (0.1, 0.1)
    BATCH_FIELDS = ("qpos", "qvel", "xpos")

    def __init__(self) -> None:
        super().__init__()
        self._tip = self.model.body("fingertip").id
        self._target = self.model.body("target").id

    @property
    def state_dim(self) -> int:
        return self.nq + self.nv + 4  # ... fingertip xy, target xy

    def initial_state(self, task, rng):
        qpos = self.init_qpos + rng.uniform(-0.1, 0.1, size=self.nq)
        qpos[-2:] = task
        qvel = self.init_qvel + rng.uniform(-0.005, 0.005, size=self.nv)
        qvel[-2:] = 0.0
        return qpos, qvel

    def state_views(self, data):
        return [data.qpos, data.qvel, data.xpos[self._tip, :2], data.xpos[self._target, :2]]

    def read_batch(self, fields, out):
        super().read_batch(fields, out)
        k, xpos = self.nq + self.nv, fields["xpos"]
        out[:, k:k + 2] = xpos[:, self._tip, :2]
        out[:, k + 2:k + 4] = xpos[:, self._target, :2]

    def observe(self, state, tasks):
        nq, nv = self.nq, self.nv
        theta = state[:, :2]
        tip, target = state[:, nq + nv:nq + nv + 2], state[:, nq + nv + 2:]
        return np.concatenate((np.cos(theta), np.sin(theta), state[:, 2:nq],
                               state[:, nq:nq + 2], tip - target), axis=1)

    def reward(self, before, after, actions, tasks):
        k = self.nq + self.nv
        distance = np.linalg.norm(before[:, k:k + 2] - tasks, axis=1)
        reward = -distance - np.einsum("ma,ma->m", actions, actions)
        drifted = np.abs(after[:, self.nq - 2:self.nq] - tasks).max(axis=1) > DRIFT_TOLERANCE
        return reward, -distance, drifted
