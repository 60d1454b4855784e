"""`TaskFeedingVectorEnv`: every sampled task reaches exactly one episode, in every vector mode."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
torch = pytest.importorskip("torch")

from pdts import DRM, ERM  # noqa: E402
from pdts.errors import InputDataError  # noqa: E402
from pdts.integrations.gymnasium import (  # noqa: E402
    TICKET_KEY,
    TaskFeeder,
    TaskFeedingVectorEnv,
    task_env_fns,
)

torch.set_num_threads(1)


def make_vec(make_toy, kind: str, mode: str, n: int = 3, max_len: int = 6):
    cls = gymnasium.vector.SyncVectorEnv if kind == "sync" else gymnasium.vector.AsyncVectorEnv
    return cls(task_env_fns(lambda: make_toy(max_len), n), autoreset_mode=mode)


def check_batches(batches, feeder):
    tickets = np.concatenate([b.tickets for b in batches]).tolist()
    assert len(set(tickets)) == len(tickets), "a task reached two episodes"
    for b in batches:
        # reward per step = task, so the return says which task the episode really ran
        np.testing.assert_allclose(b.returns, b.tasks[:, 0] * b.lengths, rtol=1e-6)
        assert (b.lengths >= 1).all()
    # every ticket ever drawn is exactly one of: judged, finished in an open batch, unfinished
    # (running / on deck), or waiting in the queue -- none lost, none duplicated
    open_done = [int(t) for b in feeder.open_batches for t in b.tickets[b.finished]]
    every = tickets + open_done + feeder.unfinished + feeder.queued
    assert sorted(every) == list(range(feeder.tickets_drawn))


@pytest.mark.parametrize("kind", ["sync", "async"])
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
@pytest.mark.parametrize("make_sampler", [lambda s: ERM(s, 4, seed=0),
                                          lambda s: DRM(s, 5, seed=0)], ids=["erm4", "drm5"])
def test_vector_env_delivers_each_task_to_exactly_one_episode(kind, mode, make_sampler,
                                                               make_toy, toy_space):
    n = 3  # does not divide the batch sizes 4 and 10
    sampler = make_sampler(toy_space)
    env = TaskFeedingVectorEnv(make_vec(make_toy, kind, mode, n), sampler)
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
    assert len(feeder.running) == n - int(env.awaiting_reset.sum())  # NEXT_STEP: ended, not reset
    if mode == "NextStep":  # NEXT_STEP reset steps are not transitions
        total_lengths = sum(int(b.lengths.sum()) for b in batches)
        assert feeder.num_steps >= total_lengths
        assert feeder.num_steps < 60 * n


def test_disabled_autoreset_with_masked_resets(make_toy, toy_space):
    n = 3
    env = TaskFeedingVectorEnv(make_vec(make_toy, "sync", "Disabled", n), ERM(toy_space, 4, seed=1))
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


def test_full_reset_mid_episode_gives_cut_tasks_a_complete_episode(make_toy, toy_space):
    n = 2
    env = TaskFeedingVectorEnv(make_vec(make_toy, "sync", "NextStep", n, max_len=30),
                               TaskFeeder(ERM(toy_space, 3, seed=2)))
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


def test_vector_env_argument_errors(make_toy, toy_space):
    venv = gymnasium.vector.SyncVectorEnv([make_toy, make_toy])
    with pytest.raises(InputDataError, match="TaskSlotWrapper"):  # not a silent set_attr
        TaskFeedingVectorEnv(venv, ERM(toy_space, 2, seed=0))
    slotted = make_vec(make_toy, "sync", "NextStep", 2)
    with pytest.raises(InputDataError, match="feeder_options"):
        TaskFeedingVectorEnv(slotted, TaskFeeder(ERM(toy_space, 2, seed=0)), warmup_steps=3)
    with pytest.raises(InputDataError, match="TaskFeeder or TaskSampler"):
        TaskFeedingVectorEnv(slotted, "erm")
