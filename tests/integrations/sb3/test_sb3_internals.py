"""The SB3 internals the callback relies on still exist (the SB3 range is pinned in pyproject).

This is the one test that reads private attributes: when the envs were reset inside `learn`
before the callback could deal tasks, the callback resets them again and sets the model's rollout
state (`_last_obs`, `_last_episode_starts`, `_last_original_obs`) as SB3's `_setup_learn` does;
`TaskReplayBuffer` builds minibatches with `ReplayBuffer._get_samples`.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import TD3  # noqa: E402
from stable_baselines3.common.base_class import BaseAlgorithm  # noqa: E402
from stable_baselines3.common.buffers import ReplayBuffer  # noqa: E402

from pdts import ERM  # noqa: E402
from pdts.integrations.sb3 import (  # noqa: E402
    TaskReplayBuffer,
    TaskSamplingCallback,
    make_task_vec_env,
)


def test_setup_learn_still_sets_the_rollout_state_the_callback_replaces():
    source = inspect.getsource(BaseAlgorithm._setup_learn)
    for name in ("_last_obs", "_last_episode_starts", "_last_original_obs"):
        assert f"self.{name} =" in source, name
    assert "callback.init_callback" in inspect.getsource(BaseAlgorithm._init_callback)
    assert "_get_samples" in vars(ReplayBuffer)


def test_the_callbacks_reset_reaches_the_model_and_its_updates_are_sb3s(make_toy, toy_space):
    venv = make_task_vec_env(lambda: make_toy(max_len=50, truncate=True), 2)
    model = TD3("MlpPolicy", venv, learning_starts=0, buffer_size=500, batch_size=8,
                policy_kwargs={"net_arch": [8]}, replay_buffer_class=TaskReplayBuffer,
                device="cpu", seed=0)
    cb = TaskSamplingCallback(ERM(toy_space, 4, seed=0), learning_starts=4)
    model.learn(20, callback=cb)  # initialised inside learn: the callback resets once more
    # the first stored observations are those of the callback's reset: tickets 0 and 1's tasks
    # (obs = (level, t)), not the untracked episodes of SB3's own reset
    first = model.replay_buffer.observations[:2, 0]
    expected = ERM(toy_space, 4, seed=0).sample()[:2, 0]
    np.testing.assert_allclose(first[:, 0], expected, rtol=1e-6)
    np.testing.assert_array_equal(first[:, 1], [0.0, 0.0])
    assert model._n_updates == cb.gradient_updates > 0
    assert model._last_episode_starts.shape == (2,)
