"""Feed a task sampler's tasks to the episodes of task-conditioned Gymnasium envs.

A task-conditioned env takes its task at reset (`reset(options={"task": task})`) and reports it in
`info["task"]` (the contract of `pdts.envs`); `TaskConditionedWrapper` gives that contract to any
env that only has a `set_task(task)` method. `TaskSlotWrapper` gives each sub-env a deck slot (the
task its next episode runs) and reports tickets, returns and lengths in `info`;
`TaskFeedingVectorEnv` drives a `pdts.feeding.TaskFeeder` from a Gymnasium `VectorEnv` of such
sub-envs, so user code stays a plain `reset`/`step` loop.

- `wrappers`: `TaskConditionedWrapper`, `TaskSlotWrapper`, `task_env_fns`, `check_task_slots`.
- `vector`: `TaskFeedingVectorEnv`.
- The bookkeeping (`TaskFeeder`, `CompletedBatch`, the `info` keys) lives in `pdts.feeding`, which
  needs no gymnasium; it is re-exported here.
"""

from pdts.errors import MissingDependencyError

try:
    import gymnasium  # noqa: F401
    from gymnasium.vector import AutoresetMode  # noqa: F401  (gymnasium >= 1.0)
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise MissingDependencyError(
        "pdts.integrations.gymnasium needs gymnasium>=1.0: pip install 'pdts[gym]'"
    ) from exc

from pdts.feeding import (  # noqa: E402
    DONE_KEY,
    LENGTH_KEY,
    RETURN_KEY,
    TICKET_KEY,
    UNTRACKED,
    CompletedBatch,
    TaskFeeder,
)
from pdts.integrations.gymnasium.vector import TaskFeedingVectorEnv  # noqa: E402
from pdts.integrations.gymnasium.wrappers import (  # noqa: E402
    TaskConditionedWrapper,
    TaskSlotWrapper,
    check_task_slots,
    task_env_fns,
)

__all__ = [
    "DONE_KEY",
    "LENGTH_KEY",
    "RETURN_KEY",
    "TICKET_KEY",
    "UNTRACKED",
    "CompletedBatch",
    "TaskConditionedWrapper",
    "TaskFeeder",
    "TaskFeedingVectorEnv",
    "TaskSlotWrapper",
    "check_task_slots",
    "task_env_fns",
]
