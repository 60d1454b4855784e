"""Task-conditioned Gymnasium versions of the paper's three domain-randomisation environments.

- `pdts/LunarLanderDR-v0`: main engine power in [4, 20], default 13.0; obs 8, act 2; 1000 steps.
  (`LunarLanderDR(task_low=1, task_high=23)` for the out-of-distribution test.)
- `pdts/LunarLanderDR-authors-v0`: the same with side engine power 6.0, as in the authors' code
  (gymnasium's is 0.6).
- `pdts/LunarLanderDR-landable-v0`: main engine power in [8, 20] only. Below about 7.4 the main
  engine at full throttle is weaker than gravity, so a fifth of the paper's range ends in a crash
  whatever the policy does (`benchmarks/lunar_physics.py`, docs/results/dr.md); not the paper's.
- `pdts/PusherDR-v0`: puck frictionloss in [0.004, 0.01] and damping in [0.01, 0.025], default
  (0.01, 0.025); obs 12, act 3; 100 steps.
- `pdts/PusherDR-near-v0`: the same with gymnasium Pusher-v5's arm-to-puck reward term (weight
  0.5 on the puck-fingertip distance), which the authors' reward lacks; not the paper's task.
- `pdts/PusherDR-vel-v0`: the same task with the puck's velocity in the observation (obs 14);
  not the authors' observation.
- `pdts/ErgoReacherDR-v0`: 4 servo force limits in [0.1, 2] N m, then 4 max joint velocities in
  [2, 20] rad/s, default (1, 1, 1, 1, 18, 18, 18, 18); obs 10, act 4; 100 steps.

Importing this package registers the ids with gymnasium (its convention), the five Meta-RL ids of
`pdts.envs.metarl` (`METARL_ENV_IDS`) included, so `gymnasium.make("pdts/LunarLanderDR-v0")` and
`gymnasium.make("pdts/ReacherPos-v0")` work after `import pdts.envs`, and
`gymnasium.make("pdts.envs:pdts/LunarLanderDR-v0")` works with no import at all. Each env has `task_space` (a
`pdts.spaces.Box`), `default_task`, `task` and `set_task(task)` (pending until the next reset);
`reset(options={"task": task})` sets the task directly and `info["task"]` is returned by `reset`
and every `step` (see `pdts.envs._task`). Gymnasium >= 1.0 wrappers do not forward attributes, so
call these on `env.unwrapped`.

The entry points are strings: the env modules (and Box2D / MuJoCo) are imported only when an env
is made or its class is accessed here. Without gymnasium installed the import registers nothing
(`register_envs()` then says what to install).
"""

from __future__ import annotations

from typing import Any

from pdts.errors import MissingDependencyError

#: the lowest main engine power of `pdts/LunarLanderDR-landable-v0` (thrust/weight 1.08)
LANDABLE_LOW = 8.0

ENV_IDS = (
    "pdts/LunarLanderDR-v0",
    "pdts/LunarLanderDR-authors-v0",
    "pdts/LunarLanderDR-landable-v0",
    "pdts/PusherDR-v0",
    "pdts/PusherDR-near-v0",
    "pdts/PusherDR-vel-v0",
    "pdts/ErgoReacherDR-v0",
)

_SPECS: tuple[tuple[str, str, int, dict[str, Any]], ...] = (
    ("pdts/LunarLanderDR-v0", "pdts.envs.lunar_lander:LunarLanderDR", 1000, {}),
    (
        "pdts/LunarLanderDR-authors-v0",
        "pdts.envs.lunar_lander:LunarLanderDR",
        1000,
        {"side_engine_power": 6.0},
    ),
    ("pdts/LunarLanderDR-landable-v0", "pdts.envs.lunar_lander:LunarLanderDR", 1000,
     {"task_low": LANDABLE_LOW}),
    ("pdts/PusherDR-v0", "pdts.envs.pusher:PusherDR", 100, {}),
    ("pdts/PusherDR-near-v0", "pdts.envs.pusher:PusherDR", 100, {"reward_near_weight": 0.5}),
    ("pdts/PusherDR-vel-v0", "pdts.envs.pusher:PusherDR", 100, {"observe_puck_velocity": True}),
    ("pdts/ErgoReacherDR-v0", "pdts.envs.ergo_reacher:ErgoReacherDR", 100, {}),
)

# The Meta-RL ids are registered here too, so that `import pdts.envs` makes every pdts id, and
# not in `pdts.envs.metarl`, whose import loads MuJoCo. That is why each horizon is written here
# beside its family's `HORIZON` (a test checks they agree).
_METARL_SPECS: tuple[tuple[str, str, int, dict[str, Any]], ...] = tuple(
    (f"pdts/{name}-v0", f"pdts.envs.metarl.env:{name}", horizon, {})
    for name, horizon in (
        ("HalfCheetahVel", 200),
        ("HalfCheetahMassVel", 200),
        ("Walker2dVel", 200),
        ("Walker2dMassVel", 200),
        ("ReacherPos", 50),
    )
)
METARL_ENV_IDS = tuple(spec[0] for spec in _METARL_SPECS)

_CLASSES = {
    "LunarLanderDR": "pdts.envs.lunar_lander",
    "PusherDR": "pdts.envs.pusher",
    "ErgoReacherDR": "pdts.envs.ergo_reacher",
    "TaskConditionedEnv": "pdts.envs._task",
}

__all__ = ["ENV_IDS", "METARL_ENV_IDS", "ErgoReacherDR", "LunarLanderDR", "PusherDR", "TaskConditionedEnv",
           "register_envs"]


def register_envs() -> None:
    """Register the pdts env ids (DR and Meta-RL) with gymnasium; ids already there are left alone.

    Importing `pdts.envs` already did this; calling it again is harmless."""
    try:
        import gymnasium
    except ImportError as exc:
        raise MissingDependencyError(
            "the pdts envs need gymnasium>=1.0: pip install 'pdts[gym]'"
        ) from exc

    for env_id, entry_point, max_steps, kwargs in _SPECS + _METARL_SPECS:
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id, entry_point=entry_point, max_episode_steps=max_steps, kwargs=dict(kwargs)
        )


try:
    register_envs()
except MissingDependencyError:  # a core-only install can still import the package
    pass


def __getattr__(name: str) -> Any:
    """Import an env class lazily, so `import pdts.envs` does not pull in Box2D or MuJoCo."""
    if name in _CLASSES:
        import importlib

        return getattr(importlib.import_module(_CLASSES[name]), name)
    raise AttributeError(f"module 'pdts.envs' has no attribute {name!r}")
