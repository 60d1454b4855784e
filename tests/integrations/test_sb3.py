"""SB3 callback: task delivery through DummyVecEnv's auto-reset, and DRM/GDRM acting on TD3."""

from __future__ import annotations

import io
import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces
from stable_baselines3 import PPO, TD3

from pdts import DRM, ERM, GDRM, Box
from pdts.errors import InputDataError
from pdts.integrations.gymnasium import TICKET_KEY, TaskConditionedWrapper
from pdts.integrations.sb3 import TaskReplayBuffer, TaskSamplingCallback, make_task_vec_env

torch.set_num_threads(1)
SPACE = Box([0.0], [1.0], names=["level"])


class ToyTaskEnv(gymnasium.Env):
    """Reward per step = the task, so every stored transition says which task it came from."""

    def __init__(self, max_len: int = 6) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.max_len, self.level, self.t, self.length = max_len, 0.5, 0, 1

    def set_task(self, task: np.ndarray) -> None:
        self.level = float(task[0])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.length = 0, int(self.np_random.integers(1, self.max_len + 1))
        return np.array([self.t], np.float32), {}

    def step(self, action):
        self.t += 1
        truncated = self.t >= self.length
        return np.array([self.t], np.float32), self.level, False, truncated, {}


def venv(n: int = 3):
    return make_task_vec_env(lambda: TaskConditionedWrapper(ToyTaskEnv(), task_space=SPACE), n)


def td3(env, **kw):
    return TD3("MlpPolicy", env, learning_starts=0, buffer_size=5000, batch_size=16,
               policy_kwargs={"net_arch": [8]}, replay_buffer_class=TaskReplayBuffer,
               device="cpu", seed=0, **kw)


def run(sampler, steps=240, n=3, learning_starts=20, **kw):
    model = td3(venv(n), **kw)
    callback = TaskSamplingCallback(sampler, learning_starts=learning_starts)
    batches = []
    callback.feeder.add_listener(batches.append)
    model.learn(steps, callback=callback)
    return model, callback, batches


def check_delivery(batches):
    tickets = np.concatenate([b.tickets for b in batches]).tolist()
    assert len(set(tickets)) == len(tickets)
    for b in batches:  # the return proves the episode ran the ticket's task
        np.testing.assert_allclose(b.returns, b.tasks[:, 0] * b.lengths, rtol=1e-6)


@pytest.mark.parametrize("make", [lambda: ERM(SPACE, 4, seed=0), lambda: DRM(SPACE, 5, seed=0),
                                  lambda: GDRM(SPACE, 4, eta=2.0, seed=0)],
                         ids=["erm4", "drm5", "gdrm4"])
def test_callback_delivers_each_task_to_exactly_one_episode(make):
    sampler = make()
    model, cb, batches = run(sampler)
    assert len(batches) == sampler.num_updates >= 5
    check_delivery(batches)
    feeder = cb.feeder
    # every transition belongs to exactly one tracked episode
    running_steps = sum(e.pdts_current_ticket() >= 0 and e._length
                        for e in (w for w in model.env.envs))
    open_steps = sum(int(b["lengths"].sum()) for b in feeder._batches.values())
    judged_steps = sum(int(b.lengths.sum()) for b in batches)
    assert judged_steps + open_steps + running_steps == cb.env_steps_total == 240
    assert len(feeder.running) == 3


def test_drm_learns_only_from_the_worst_half():
    model, cb, batches = run(DRM(SPACE, 3, seed=0), steps=300)
    rb = model.replay_buffer
    kept = {np.float32(t) for b in batches for t, w in zip(b.tasks[:, 0], b.weights) if w > 0}
    dropped = {np.float32(t) for b in batches for t, w in zip(b.tasks[:, 0], b.weights) if w == 0}
    for b in batches:  # the kept half is the worst half (lowest returns)
        keep = b.weights > 0
        assert keep.sum() == 3 and b.returns[keep].max() <= b.returns[~keep].min()
    stored = set(np.unique(rb.rewards[: rb.pos, 0]).tolist())
    assert len(batches) >= 4 and len(stored) >= 6
    assert stored <= kept and not stored & dropped  # no transition of a better episode
    assert rb.num_committed == sum(int(b.lengths[b.weights > 0].sum()) for b in batches)
    assert rb.num_committed + rb.num_dropped + rb.num_held == rb.num_seen == cb.env_steps_total
    assert cb.env_steps_trained == rb.num_committed < 0.7 * cb.env_steps_total
    # the TD3 update schedule follows the transitions that entered training
    assert abs(model._n_updates - (rb.num_committed - 20) / 3) <= 3


def test_gdrm_weights_are_stored_per_transition_and_sampled_proportionally():
    model, _cb, batches = run(GDRM(SPACE, 4, eta=3.0, seed=0), steps=300)
    rb = model.replay_buffer
    weight_of = {np.float32(t): w for b in batches for t, w in zip(b.tasks[:, 0], b.weights)}
    for b in batches:
        risks = -b.returns
        expected = 4 * np.exp(3.0 * risks) / np.exp(3.0 * risks).sum()
        np.testing.assert_allclose(b.weights, expected)
    for p in range(rb.pos):
        assert rb.weights[p] == pytest.approx(weight_of[rb.rewards[p, 0]])

    buffer = TaskReplayBuffer(100, spaces.Box(-1, 1, (1,)), spaces.Box(-1, 1, (1,)), "cpu",
                              n_envs=2, hold=True)
    for step in range(5):  # two episodes of 5 steps, tickets 0 and 1; ticket 2 with one row
        buffer.add(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)), np.array([0.0, 1.0]),
                   np.array([step == 4] * 2), [{TICKET_KEY: 0}, {TICKET_KEY: 1}])
    buffer.add(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.array([2.0]),
               np.array([True]), [{TICKET_KEY: 2}])
    assert buffer.size() == 0 and buffer.num_held == 11
    buffer.judge([0, 1, 2], [0.5, 3.0, 0.0])
    assert buffer.size() == 10 and buffer.num_dropped == 1
    np.random.seed(0)
    idx = buffer.sample_indices(40000)
    share = (buffer.rewards[idx, 0] == 1.0).mean()
    assert share == pytest.approx(3.0 / 3.5, abs=0.01)
    assert not (buffer.rewards[idx, 0] == 2.0).any()


def test_no_update_before_learning_starts_then_sb3s_schedule_for_erm():
    model, cb, _ = run(ERM(SPACE, 4, seed=0), steps=30, learning_starts=60)
    assert model._n_updates == 0 and model.replay_buffer.size() == 30
    model.learn(270, callback=cb, reset_num_timesteps=False)
    assert cb.env_steps_trained == cb.env_steps_total == 300
    assert model._n_updates == (300 - 60) // 3 + 1


def test_weighted_sampler_needs_the_task_buffer_and_warns_on_policy():
    model = TD3("MlpPolicy", venv(2), learning_starts=0, buffer_size=100, device="cpu",
                policy_kwargs={"net_arch": [8]})
    with pytest.raises(InputDataError, match="TaskReplayBuffer"):
        model.learn(10, callback=TaskSamplingCallback(DRM(SPACE, 2, seed=0)))
    ppo = PPO("MlpPolicy", venv(2), n_steps=16, batch_size=16, n_epochs=1, device="cpu",
              policy_kwargs={"net_arch": [8]})
    cb = TaskSamplingCallback(ERM(SPACE, 3, seed=0))
    batches = []
    cb.feeder.add_listener(batches.append)
    ppo.learn(64, callback=cb)
    check_delivery(batches)
    assert cb.env_steps_total == cb.env_steps_trained == 64 and len(batches) >= 3
    with pytest.warns(UserWarning, match="on-policy"):
        ppo.learn(16, callback=TaskSamplingCallback(DRM(SPACE, 2, seed=0)))


def test_callback_resumes_from_a_checkpoint_without_losing_or_repeating_tasks():
    model, cb, first = run(DRM(SPACE, 3, seed=0), steps=150)
    model_bytes, buffer_bytes = io.BytesIO(), io.BytesIO()
    model.save(model_bytes)
    model.save_replay_buffer(buffer_bytes)
    state = cb.state_dict()
    running = cb.feeder.unfinished

    env2 = venv(3)
    model2 = TD3.load(io.BytesIO(model_bytes.getvalue()), env=env2, device="cpu")
    model2.load_replay_buffer(io.BytesIO(buffer_bytes.getvalue()))
    cb2 = TaskSamplingCallback(DRM(SPACE, 3, seed=123), learning_starts=20)
    assert cb2.load_state_dict(state) == running
    second = []
    cb2.feeder.add_listener(second.append)
    model2.learn(150, callback=cb2, reset_num_timesteps=False)
    check_delivery(first + second)
    rb = model2.replay_buffer
    assert rb.num_committed + rb.num_dropped + rb.num_held == rb.num_seen
    assert set(rb.held_tickets) <= set(cb2.feeder.unfinished) | {
        int(t) for b in cb2.feeder._batches.values() for t in range(b["first"],
                                                                    b["first"] + 6)}
    assert cb2.env_steps_total == 300


def test_learn_with_reset_num_timesteps_reprimes_the_envs():
    model, cb, batches = run(ERM(SPACE, 4, seed=0), steps=60)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.learn(60, callback=cb)  # SB3 resets the envs: the callback notices and re-primes
    check_delivery(batches)
    assert cb.env_steps_total == 120
