"""Gymnasium integration: every sampled task reaches exactly one episode, in every vector mode."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces

from pdts import DRM, ERM, PDTS, Box, RiskLearnerConfig
from pdts.errors import InputDataError
from pdts.integrations.gymnasium import (
    TICKET_KEY,
    TaskConditionedWrapper,
    TaskFeeder,
    TaskFeedingVectorEnv,
    TaskSlotWrapper,
    task_env_fns,
)

torch.set_num_threads(1)
SPACE = Box([0.0], [1.0], names=["level"])


class ToyTaskEnv(gymnasium.Env):
    """Reward per step = the task (so a return identifies its task); random episode lengths.

    Like many user envs, `set_task` applies at once (the wrapper only calls it at reset)."""

    def __init__(self, max_len: int = 6) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.max_len, self.level, self.t, self.length = max_len, 0.5, 0, 1

    def set_task(self, task: np.ndarray) -> None:
        self.level = float(task[0])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.length = 0, int(self.np_random.integers(1, self.max_len + 1))
        return np.array([self.level], np.float32), {}

    def step(self, action):
        self.t += 1
        return np.array([self.level], np.float32), self.level, self.t >= self.length, False, {}


def toy() -> gymnasium.Env:
    return TaskConditionedWrapper(ToyTaskEnv(), task_space=SPACE)


def make_vec(kind: str, mode: str, n: int = 3):
    cls = gymnasium.vector.SyncVectorEnv if kind == "sync" else gymnasium.vector.AsyncVectorEnv
    return cls(task_env_fns(toy, n), autoreset_mode=mode)


def check_batches(batches, feeder):
    tickets = np.concatenate([b.tickets for b in batches]).tolist()
    assert len(set(tickets)) == len(tickets), "a task reached two episodes"
    for b in batches:
        # reward per step = task, so the return says which task the episode really ran
        np.testing.assert_allclose(b.returns, b.tasks[:, 0] * b.lengths, rtol=1e-6)
        assert (b.lengths >= 1).all()
    # every ticket ever drawn is exactly one of: finished (judged batch or batch still open),
    # unfinished (running / on deck), or waiting in the queue -- none lost, none duplicated
    open_done = [b["first"] + int(i) for b in feeder._batches.values()
                 for i in np.flatnonzero(b["done"])]
    every = tickets + open_done + feeder.unfinished + list(feeder._queue)
    assert sorted(every) == list(range(feeder._next_ticket))


@pytest.mark.parametrize("kind", ["sync", "async"])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
@pytest.mark.parametrize("make_sampler", [lambda: ERM(SPACE, 4, seed=0),
                                          lambda: DRM(SPACE, 5, seed=0)], ids=["erm4", "drm5"])
def test_vector_env_delivers_each_task_to_exactly_one_episode(kind, mode, make_sampler):
    n = 3  # does not divide the batch sizes 4 and 10
    sampler = make_sampler()
    env = TaskFeedingVectorEnv(make_vec(kind, mode, n), sampler)
    batches = []
    env.feeder.add_listener(batches.append)
    env.reset(seed=3)
    ended = 0
    tasks_seen: dict[int, float] = {}
    try:
        for _ in range(60):
            _, _reward, term, trunc, info = env.step(env.action_space.sample())
            ended += int(np.logical_or(term, trunc).sum())
            for i in range(n):  # info["task"] always matches the ticket's task
                ticket = int(info[TICKET_KEY][i])
                if ticket >= 0 and "task" in info:
                    tasks_seen.setdefault(ticket, float(info["task"][i][0]))
    finally:
        env.close()
    feeder = env.feeder
    assert feeder.episodes_finished == ended  # every episode that ended was accounted
    assert len(batches) == feeder.batches_completed == sampler.num_updates >= 4
    check_batches(batches, feeder)
    for b in batches:
        for t, task in zip(b.tickets, b.tasks[:, 0]):
            if int(t) in tasks_seen:
                assert tasks_seen[int(t)] == pytest.approx(task)
        if isinstance(sampler, DRM):
            assert b.weights.sum() == 5 and len(b.weights) == 10
    # nothing is drawn long before it is needed: at most one deck task per sub-env waits
    assert len(feeder.unfinished) - len(feeder.running) <= n
    assert len(feeder.running) == n - int(env._needs_reset.sum())  # NEXT_STEP: ended, not reset
    if mode == "NextStep":  # NEXT_STEP reset steps are not transitions
        total_lengths = sum(int(b.lengths.sum()) for b in batches)
        assert feeder.num_steps >= total_lengths
        assert feeder.num_steps < 60 * n


def test_disabled_autoreset_with_masked_resets():
    n = 3
    env = TaskFeedingVectorEnv(make_vec("sync", "Disabled", n), ERM(SPACE, 4, seed=1))
    batches = []
    env.feeder.add_listener(batches.append)
    env.reset(seed=0)
    for _ in range(50):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        done = np.logical_or(term, trunc)
        if done.any():
            env.reset(options={"reset_mask": done})
    assert len(batches) >= 5
    check_batches(batches, env.feeder)
    assert env.feeder.num_steps == 50 * n


def test_full_reset_mid_episode_gives_cut_tasks_a_complete_episode():
    n = 2
    cls = gymnasium.vector.SyncVectorEnv
    env = TaskFeedingVectorEnv(cls(task_env_fns(lambda: TaskConditionedWrapper(
        ToyTaskEnv(max_len=30), task_space=SPACE), n)), ERM(SPACE, 3, seed=2))
    batches = []
    env.feeder.add_listener(batches.append)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    cut = env.feeder.running
    env.reset(seed=1)  # cuts both running episodes: their tasks go back and run again
    assert env.feeder.episodes_abandoned == len(cut) == n
    for _ in range(200):
        env.step(env.action_space.sample())
    check_batches(batches, env.feeder)
    finished = np.concatenate([b.tickets for b in batches]).tolist()
    assert set(cut) <= set(finished)


def test_task_conditioned_wrapper_applies_tasks_only_at_reset():
    env = toy()
    obs, info = env.reset(seed=0, options={"task": [0.25]})
    assert info["task"].tolist() == [0.25] and obs[0] == pytest.approx(0.25)
    env.set_task([0.75])  # mid-episode: pending, the running episode keeps 0.25
    _, reward, _, _, info = env.step(np.zeros(1))
    assert reward == pytest.approx(0.25) and info["task"].tolist() == [0.25]
    _, info = env.reset()
    assert info["task"].tolist() == [0.75]
    _, info = env.reset()  # sticky
    assert info["task"].tolist() == [0.75]
    with pytest.raises(InputDataError):
        env.reset(options={"task": [1.5]})  # outside the task space
    with pytest.raises(InputDataError):
        TaskConditionedWrapper(ToyTaskEnv(), task_space=SPACE, set_task="set_taks")


def test_pdts_envs_work_with_the_slot_wrapper():
    from pdts.envs import register_envs

    register_envs()
    env = TaskSlotWrapper(gymnasium.make("pdts/LunarLanderDR-v0"))
    env.pdts_deck = (7, [9.0])
    _, info = env.reset(seed=0)
    assert info[TICKET_KEY] == 7 and info["task"].tolist() == [9.0]
    assert env.unwrapped.main_engine_power == 9.0
    _, info = env.reset(seed=0)  # empty deck: untracked, task kept
    assert info[TICKET_KEY] == -1 and info["task"].tolist() == [9.0]
    env.close()


def test_missing_slot_wrapper_is_an_error_not_a_silent_set_attr():
    venv = gymnasium.vector.SyncVectorEnv([toy, toy])
    with pytest.raises(InputDataError, match="TaskSlotWrapper"):
        TaskFeedingVectorEnv(venv, ERM(SPACE, 2, seed=0))


def test_slot_wrapper_rejects_an_env_that_ignores_the_task():
    env = TaskSlotWrapper(ToyTaskEnv())  # no TaskConditionedWrapper: options["task"] ignored
    env.pdts_set_deck(0, [0.3])
    with pytest.raises(InputDataError, match="info\\['task'\\]"):
        env.reset(seed=0)


def test_feeder_ticket_errors_and_state_roundtrip():
    sampler = ERM(SPACE, 3, seed=0)
    feeder = TaskFeeder(sampler)
    t0, _task0 = feeder.issue()
    t1, _ = feeder.issue()
    feeder.start(t0)
    with pytest.raises(InputDataError):
        feeder.start(t0)  # one task, one episode
    with pytest.raises(InputDataError):
        feeder.finish(t1, 1.0)  # never started
    feeder.finish(t0, -1.0, 5)
    with pytest.raises(InputDataError):
        feeder.finish(t0, -1.0, 5)
    feeder.start(t1)
    state = feeder.state_dict()
    other = TaskFeeder(ERM(SPACE, 3, seed=99))
    requeued = other.load_state_dict(state)
    assert requeued == [t1]  # the running episode is lost with the envs: run it again
    t, task = other.issue()
    assert t == t1 and np.allclose(task, feeder.task_of(t1))
    other.start(t)
    other.finish(t, 2.0, 1)
    t2, _ = other.issue()
    other.start(t2)
    [batch] = other.finish(t2, 3.0, 1)
    assert batch.tickets.tolist() == [0, 1, 2] and batch.returns.tolist() == [-1.0, 2.0, 3.0]
    assert other.sampler.num_updates == 1


def test_warmup_draws_uniform_batches_and_still_trains_the_sampler():
    sampler = PDTS(SPACE, 4, seed=0, pool_ratio=4, objective="min", gamma=1.0,
                   risk_learner=RiskLearnerConfig.dr(steps_per_update=1))
    feeder = TaskFeeder(sampler, warmup_steps=6, seed=0)
    flags = []
    feeder.add_listener(lambda b: flags.append(b.warmup))
    for _ in range(4):
        for _ in range(4):
            ticket, _ = feeder.issue()
            feeder.start(ticket)
            feeder.finish(ticket, float(np.random.rand()), 1)
            feeder.count_steps(1)
    assert flags == [True, True, False, False]
    assert sampler.num_updates == 4 and sampler.num_evaluations == 8
    assert feeder.tasks_issued == 16
