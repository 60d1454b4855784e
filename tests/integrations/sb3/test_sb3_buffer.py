"""`TaskReplayBuffer`: held episodes enter only when judged, sampled in proportion to weight."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")

from gymnasium import spaces  # noqa: E402

from pdts.errors import InputDataError  # noqa: E402
from pdts.feeding import TICKET_KEY  # noqa: E402
from pdts.integrations.sb3 import TaskReplayBuffer  # noqa: E402


def held_buffer(**kw) -> TaskReplayBuffer:
    """Two 5-step episodes (tickets 0 and 1, rewards 0 and 1) and ticket 2 with one row."""
    buffer = TaskReplayBuffer(100, spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), "cpu",
                              n_envs=2, hold=True, **kw)
    for step in range(5):
        buffer.add(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)), np.array([0.0, 1.0]),
                   np.array([step == 4] * 2), [{TICKET_KEY: 0}, {TICKET_KEY: 1}])
    buffer.add(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.array([2.0]),
               np.array([True]), [{TICKET_KEY: 2}])
    return buffer


def test_held_episodes_enter_when_judged_and_weight_zero_drops():
    buffer = held_buffer()
    assert buffer.size() == 0 and buffer.num_held == 11 and buffer.held_tickets == [0, 1, 2]
    with pytest.raises(InputDataError, match="no transitions"):
        buffer.sample_indices(4)
    with pytest.raises(InputDataError, match="weights"):
        buffer.judge([0], [-1.0])
    buffer.judge([0, 1, 2], [0.5, 3.0, 0.0])
    assert buffer.size() == 10 and buffer.num_dropped == 1 and buffer.num_held == 0
    assert buffer.num_committed + buffer.num_dropped == buffer.num_seen == 11
    np.testing.assert_array_equal(buffer.weights[:10], [0.5] * 5 + [3.0] * 5)  # per episode


def test_weighted_sampling_is_proportional_to_weight():
    buffer = held_buffer()
    buffer.judge([0, 1, 2], [0.5, 3.0, 0.0])
    idx = buffer.sample_indices(40000)
    share = (buffer.rewards[idx, 0] == 1.0).mean()
    assert share == pytest.approx(3.0 / 3.5, abs=0.01)
    assert not (buffer.rewards[idx, 0] == 2.0).any()
    batch = buffer.sample(8)
    assert batch.observations.shape == (8, 1)


def test_a_verdict_before_the_last_row_applies_to_it_and_discard_drops_held_rows():
    buffer = TaskReplayBuffer(10, spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), "cpu",
                              hold=True)
    row = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)))
    buffer.add(*row, np.array([1.0]), np.array([False]), [{TICKET_KEY: 0}])
    buffer.judge([0], [2.0])  # judged while its last transition is still to be stored
    buffer.add(*row, np.array([1.0]), np.array([True]), [{TICKET_KEY: 0}])
    assert buffer.size() == 2 and buffer.weights[:2].tolist() == [2.0, 2.0]
    buffer.add(*row, np.array([5.0]), np.array([False]), [{TICKET_KEY: 3}])
    assert buffer.discard([3]) == 1 and buffer.num_held == 0
    buffer.add(*row, np.array([5.0]), np.array([False]), [{}])  # untracked: enters at once
    assert buffer.size() == 3
    with pytest.raises(InputDataError, match="optimize_memory_usage"):
        TaskReplayBuffer(10, spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), "cpu",
                         optimize_memory_usage=True)


def test_sampling_uses_the_buffers_own_seeded_generator():
    state = np.random.get_state()[1].copy()
    a, b = held_buffer(seed=3), held_buffer(seed=3)
    for buffer in (a, b):
        buffer.judge([0, 1, 2], [0.5, 3.0, 0.0])
    first = a.sample_indices(64)
    np.testing.assert_array_equal(first, b.sample_indices(64))
    assert (np.random.get_state()[1] == state).all(), "global NumPy RNG touched"
    assert a.seeded and not held_buffer().seeded
    clone = pickle.loads(pickle.dumps(a))  # save/load_replay_buffer pickle the buffer
    np.testing.assert_array_equal(clone.sample_indices(64), a.sample_indices(64))
    a.seed(3)
    np.testing.assert_array_equal(a.sample_indices(64), first)


def test_sb3_global_rng_draws_what_sb3s_own_buffers_draw():
    # the DR paper presets reproduce published numbers only if minibatches come from NumPy's
    # global stream, in the same calls SB3's buffers make
    buffer = held_buffer(sb3_global_rng=True)
    buffer.judge([0, 1, 2], [1.0, 1.0, 1.0])
    np.random.seed(11)
    drawn = buffer.sample_indices(32)
    np.random.seed(11)
    np.testing.assert_array_equal(drawn, np.random.randint(0, buffer.pos, size=32))
    assert buffer.seeded
    clone = pickle.loads(pickle.dumps(buffer))
    np.random.seed(12)
    first = clone.sample_indices(8)
    np.random.seed(12)
    np.testing.assert_array_equal(buffer.sample_indices(8), first)


def test_the_callback_seeds_an_unseeded_buffer_from_the_model_seed(make_toy, toy_space):
    from stable_baselines3 import TD3

    from pdts import ERM
    from pdts.integrations.sb3 import TaskSamplingCallback, make_task_vec_env

    draws = []
    for _ in range(2):
        model = TD3("MlpPolicy", make_task_vec_env(lambda: make_toy(truncate=True), 2),
                    learning_starts=0, buffer_size=200, batch_size=8, device="cpu", seed=11,
                    policy_kwargs={"net_arch": [8]}, replay_buffer_class=TaskReplayBuffer)
        model.learn(10, callback=TaskSamplingCallback(ERM(toy_space, 4, seed=0)))
        assert model.replay_buffer.seeded
        draws.append(model.replay_buffer.sample_indices(32))
    np.testing.assert_array_equal(draws[0], draws[1])
