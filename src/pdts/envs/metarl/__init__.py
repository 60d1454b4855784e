"""Task-conditioned Meta-RL envs of the paper's Sec. 5.1 on Gymnasium's v5 MuJoCo models.

| id | task (order) | horizon | reward |
|---|---|---|---|
| `pdts/HalfCheetahVel-v0` | velocity in [0, 2] | 200 | `-abs(v - v*) - 0.05 a.a` |
| `pdts/HalfCheetahMassVel-v0` | m_scale in [0.75, 1.25], velocity | 200 | same |
| `pdts/Walker2dVel-v0` | velocity in [0, 2] | 200 | `-abs(v - v*) - 0.05 a.a + 1` |
| `pdts/Walker2dMassVel-v0` | m_scale, velocity | 200 | same |
| `pdts/ReacherPos-v0` | goal_x, goal_y in [-0.2, 0.2] | 50 | `-norm(tip - goal) - a.a` |

The ids are registered by `pdts.envs` (imported first as this package's parent), so
`gymnasium.make("pdts/ReacherPos-v0")` works after `import pdts.envs`, and
`gymnasium.make("pdts.envs:pdts/ReacherPos-v0")` with no import. Where the v5
models differ from the authors' gym 0.10 ones: `docs/results/metarl.md` and the family modules.
`FAMILIES` maps each id to its `TaskFamily` class (what `pdts.metarl.rollout` steps).
"""

from __future__ import annotations

from pdts.envs import METARL_ENV_IDS as ENV_IDS
from pdts.envs import register_envs
from pdts.envs.metarl.env import (
    HalfCheetahMassVel,
    HalfCheetahVel,
    MetaRLEnv,
    ReacherPos,
    Walker2dMassVel,
    Walker2dVel,
)

_CLASSES = (HalfCheetahVel, HalfCheetahMassVel, Walker2dVel, Walker2dMassVel, ReacherPos)
FAMILIES = {f"pdts/{cls.__name__}-v0": cls.family_class for cls in _CLASSES}

__all__ = ["ENV_IDS", "FAMILIES", "HalfCheetahMassVel", "HalfCheetahVel", "MetaRLEnv",
           "ReacherPos", "Walker2dMassVel", "Walker2dVel", "register_envs"]
