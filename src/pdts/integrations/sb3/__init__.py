"""Stable-Baselines3 integration: sample each episode's task with a pdts sampler and make its
weights act on training (TD3/SAC/DDPG through a replay buffer; PPO/A2C get tasks only).

- `callback`: `TaskSamplingCallback` (task delivery through SB3's auto-reset), `make_task_vec_env`,
  `sampler_weights_act`.
- `buffer`: `TaskReplayBuffer` (holds episodes until judged; weighted sampling).
- `schedule`: `UpdateSchedule` (gradient steps follow the transitions that entered training).
- `policy`: `FastModeTD3Policy` (TD3's MLP policy with a cheaper training-mode switch).
"""

from pdts.errors import MissingDependencyError

try:
    import gymnasium  # noqa: F401
    import stable_baselines3  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise MissingDependencyError(
        "pdts.integrations.sb3 needs stable-baselines3>=2.3: pip install 'pdts[gym]'"
    ) from exc

from pdts.integrations.sb3.buffer import TaskReplayBuffer  # noqa: E402
from pdts.integrations.sb3.callback import (  # noqa: E402
    TaskSamplingCallback,
    make_task_vec_env,
    sampler_weights_act,
)
from pdts.integrations.sb3.policy import FastModeTD3Policy  # noqa: E402
from pdts.integrations.sb3.schedule import UpdateSchedule  # noqa: E402

__all__ = ["FastModeTD3Policy", "TaskReplayBuffer", "TaskSamplingCallback", "UpdateSchedule",
           "make_task_vec_env", "sampler_weights_act"]
