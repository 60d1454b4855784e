"""SB3 callback: task delivery through DummyVecEnv's auto-reset, and DRM/GDRM acting on TD3."""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest

pytest.importorskip("gymnasium")
sb3 = pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

from stable_baselines3 import PPO, TD3  # noqa: E402

from pdts import DRM, ERM, GDRM, MPTS, PDTS  # noqa: E402
from pdts.errors import InputDataError  # noqa: E402
from pdts.integrations.sb3 import (  # noqa: E402
    TaskReplayBuffer,
    TaskSamplingCallback,
    make_task_vec_env,
    sampler_weights_act,
)

torch.set_num_threads(1)


@pytest.fixture
def venv(make_toy):
    def build(n: int = 3, max_len: int = 6):
        return make_task_vec_env(lambda: make_toy(max_len, truncate=True), n)
    return build


def td3(env, **kw):
    return TD3("MlpPolicy", env, learning_starts=0, buffer_size=5000, batch_size=16,
               policy_kwargs={"net_arch": [8]}, replay_buffer_class=TaskReplayBuffer,
               device="cpu", seed=0, **kw)


@pytest.fixture
def run(venv):
    def go(sampler, steps=240, n=3, learning_starts=20, **kw):
        model = td3(venv(n), **kw)
        callback = TaskSamplingCallback(sampler, learning_starts=learning_starts)
        batches = []
        callback.feeder.add_listener(batches.append)
        model.learn(steps, callback=callback)
        return model, callback, batches
    return go


def check_delivery(batches):
    tickets = np.concatenate([b.tickets for b in batches]).tolist()
    assert len(set(tickets)) == len(tickets)
    for b in batches:  # the return proves the episode ran the ticket's task
        np.testing.assert_allclose(b.returns, b.tasks[:, 0] * b.lengths, rtol=1e-6)


def test_weights_act_exactly_for_samplers_that_return_weights(toy_space):
    assert [sampler_weights_act(cls(toy_space, 4, seed=0)) for cls in (ERM, MPTS, PDTS)] == \
        [False] * 3
    assert sampler_weights_act(DRM(toy_space, 4, seed=0))
    assert sampler_weights_act(GDRM(toy_space, 4, seed=0))


@pytest.mark.parametrize("make", [lambda s: ERM(s, 4, seed=0), lambda s: DRM(s, 5, seed=0),
                                  lambda s: GDRM(s, 4, eta=2.0, seed=0)],
                         ids=["erm4", "drm5", "gdrm4"])
def test_callback_delivers_each_task_to_exactly_one_episode(make, run, toy_space):
    sampler = make(toy_space)
    model, cb, batches = run(sampler)
    assert len(batches) == sampler.num_updates >= 5
    check_delivery(batches)
    feeder = cb.feeder
    # every transition belongs to exactly one tracked episode
    running_steps = sum(model.env.env_method("pdts_episode_length"))
    assert all(t >= 0 for t in model.env.env_method("pdts_current_ticket"))
    open_steps = sum(int(b.lengths.sum()) for b in feeder.open_batches)
    judged_steps = sum(int(b.lengths.sum()) for b in batches)
    assert judged_steps + open_steps + running_steps == cb.env_steps_total == 240
    assert len(feeder.running) == 3


def test_drm_learns_only_from_the_worst_half(run, toy_space):
    model, cb, batches = run(DRM(toy_space, 3, seed=0), steps=300)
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
    assert abs(cb.gradient_updates - (rb.num_committed - 20) / 3) <= 3


def test_gdrm_weights_are_stored_per_transition(run, toy_space):
    model, _cb, batches = run(GDRM(toy_space, 4, eta=3.0, seed=0), steps=300)
    rb = model.replay_buffer
    weight_of = {np.float32(t): w for b in batches for t, w in zip(b.tasks[:, 0], b.weights)}
    for b in batches:
        risks = -b.returns
        expected = 4 * np.exp(3.0 * risks) / np.exp(3.0 * risks).sum()
        np.testing.assert_allclose(b.weights, expected)
    for p in range(rb.pos):
        assert rb.weights[p] == pytest.approx(weight_of[rb.rewards[p, 0]])


def test_no_update_before_learning_starts_then_sb3s_schedule_for_erm(run, toy_space):
    model, cb, _ = run(ERM(toy_space, 4, seed=0), steps=30, learning_starts=60)
    assert cb.gradient_updates == 0 and model.replay_buffer.size() == 30
    assert model.gradient_steps == 1  # the model's own setting is back after learn
    model.learn(270, callback=cb, reset_num_timesteps=False)
    assert cb.env_steps_trained == cb.env_steps_total == 300
    assert cb.gradient_updates == (300 - 60) // 3 + 1


def test_episode_based_train_freq_keeps_sb3s_own_schedule(run, toy_space):
    _, cb, batches = run(ERM(toy_space, 4, seed=0), steps=120, n=1, learning_starts=0,
                         train_freq=(1, "episode"), gradient_steps=2)
    check_delivery(batches)
    assert cb.gradient_updates > 0 and cb.gradient_updates % 2 == 0


def test_weighted_sampler_needs_the_task_buffer_and_warns_on_policy(venv, toy_space):
    model = TD3("MlpPolicy", venv(2), learning_starts=0, buffer_size=100, device="cpu",
                policy_kwargs={"net_arch": [8]})
    with pytest.raises(InputDataError, match="TaskReplayBuffer"):
        model.learn(10, callback=TaskSamplingCallback(DRM(toy_space, 2, seed=0)))
    ppo = PPO("MlpPolicy", venv(2), n_steps=16, batch_size=16, n_epochs=1, device="cpu",
              policy_kwargs={"net_arch": [8]})
    cb = TaskSamplingCallback(ERM(toy_space, 3, seed=0))
    batches = []
    cb.feeder.add_listener(batches.append)
    ppo.learn(64, callback=cb)
    check_delivery(batches)
    assert cb.env_steps_total == cb.env_steps_trained == 64 and len(batches) >= 3
    with pytest.warns(UserWarning, match="on-policy"):
        ppo.learn(16, callback=TaskSamplingCallback(DRM(toy_space, 2, seed=0)))


def test_callback_argument_errors(toy_space):
    with pytest.raises(InputDataError, match="learning_starts"):
        TaskSamplingCallback(ERM(toy_space, 2, seed=0), learning_starts=-1)
    with pytest.raises(InputDataError, match="updates_per_transition"):
        TaskSamplingCallback(ERM(toy_space, 2, seed=0), updates_per_transition=-0.5)
    cb = TaskSamplingCallback(ERM(toy_space, 2, seed=0), learning_starts=5)
    cb.learning_starts, cb.updates_per_transition = 7, 0.5
    assert (cb.schedule.learning_starts, cb.schedule.updates_per_transition) == (7, 0.5)
    with pytest.raises(InputDataError, match="learning_starts"):
        cb.learning_starts = -3


def test_initialised_before_learn_sb3s_own_reset_starts_the_first_tasks(
        make_toy, toy_env_cls, toy_space):
    envs = []

    def make():
        env = make_toy(max_len=50, truncate=True)
        envs.append(env.unwrapped)
        return env

    expected = []  # episode lengths of a reset seeded with env_seed (5, 6)
    for i in range(2):
        probe = toy_env_cls(50, True)
        probe.reset(seed=5 + i)
        expected.append(probe.length)
    assert min(expected) > 1  # so one step ends no episode
    model = td3(make_task_vec_env(make, 2))
    cb = TaskSamplingCallback(ERM(toy_space, 4, seed=0), env_seed=5)
    cb.init_callback(model)  # deals the first tasks now
    assert cb.slots.deck == [0, 1] and [e.resets for e in envs] == [0, 0]
    model.learn(2, callback=cb)
    assert [e.resets for e in envs] == [1, 1]  # no extra reset: SB3's own started tickets 0, 1
    assert [e.length for e in envs] == expected  # ... seeded with env_seed
    assert cb.slots.current == [0, 1] and cb.slots.deck == [2, 3]


def test_initialised_inside_learn_resets_once_more_with_the_dealt_tasks(make_toy, toy_space):
    envs = []

    def make():
        env = make_toy(max_len=50, truncate=True)
        envs.append(env.unwrapped)
        return env

    model = td3(make_task_vec_env(make, 2))
    cb = TaskSamplingCallback(ERM(toy_space, 4, seed=0))
    model.learn(4, callback=cb)
    assert [e.resets for e in envs] == [2, 2]  # SB3's reset ran untracked episodes: redone
    assert cb.slots.current == [0, 1] and cb.feeder.episodes_started == 2


def test_callback_resumes_from_a_checkpoint_without_losing_or_repeating_tasks(
        run, venv, toy_space):
    model, cb, first = run(DRM(toy_space, 3, seed=0), steps=150)
    model_bytes, buffer_bytes = io.BytesIO(), io.BytesIO()
    model.save(model_bytes)
    model.save_replay_buffer(buffer_bytes)
    state = cb.state_dict()
    running = cb.feeder.unfinished

    env2 = venv(3)
    model2 = TD3.load(io.BytesIO(model_bytes.getvalue()), env=env2, device="cpu")
    model2.load_replay_buffer(io.BytesIO(buffer_bytes.getvalue()))
    cb2 = TaskSamplingCallback(DRM(toy_space, 3, seed=123), learning_starts=20)
    assert cb2.load_state_dict(state) == running
    assert cb2.gradient_updates == cb.gradient_updates
    second = []
    cb2.feeder.add_listener(second.append)
    model2.learn(150, callback=cb2, reset_num_timesteps=False)
    check_delivery(first + second)
    rb = model2.replay_buffer
    assert rb.num_committed + rb.num_dropped + rb.num_held == rb.num_seen
    open_tickets = {int(t) for b in cb2.feeder.open_batches for t in b.tickets}
    assert set(rb.held_tickets) <= set(cb2.feeder.unfinished) | open_tickets
    assert cb2.env_steps_total == 300


def test_learn_with_reset_num_timesteps_reprimes_the_envs(run, toy_space):
    model, cb, batches = run(ERM(toy_space, 4, seed=0), steps=60)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.learn(60, callback=cb)  # SB3 resets the envs: the callback notices and re-primes
    check_delivery(batches)
    assert cb.env_steps_total == 120 and cb.feeder.episodes_abandoned == 3
