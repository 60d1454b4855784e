"""Task feeding bookkeeping (`pdts.feeding`): tickets reach exactly one complete episode."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from pdts import DRM, ERM, PDTS, Box, RiskLearnerConfig
from pdts.errors import InputDataError
from pdts.feeding import UNTRACKED, SlotTracker, TaskFeeder

SPACE = Box([0.0], [1.0], names=["level"])


def ledger_is_complete(feeder: TaskFeeder, judged: list) -> None:
    """Every ticket ever drawn is exactly one of: judged, finished in an open batch, handed out
    and unfinished, or waiting in the queue."""
    tickets = [int(t) for b in judged for t in b.tickets]
    open_done = [int(t) for b in feeder.open_batches for t in b.tickets[b.finished]]
    every = tickets + open_done + feeder.unfinished + feeder.queued
    assert sorted(every) == list(range(feeder.tickets_drawn))


def test_importing_feeding_needs_no_rl_library():
    code = ("import sys, pdts.feeding\n"
            "bad = [m for m in ('gymnasium', 'stable_baselines3') if m in sys.modules]\n"
            "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_feeder_ticket_errors_and_state_roundtrip():
    feeder = TaskFeeder(ERM(SPACE, 3, seed=0))
    t0, _ = feeder.issue()
    t1, _ = feeder.issue()
    feeder.start(t0)
    with pytest.raises(InputDataError):
        feeder.start(t0)  # one task, one episode
    with pytest.raises(InputDataError):
        feeder.finish(t1, 1.0)  # never started
    with pytest.raises(InputDataError, match="finite"):
        feeder.finish(t0, float("nan"))
    feeder.finish(t0, -1.0, 5)
    with pytest.raises(InputDataError):
        feeder.finish(t0, -1.0, 5)
    feeder.start(t1)
    [open_batch] = feeder.open_batches
    assert open_batch.finished.tolist() == [True, False, False]
    assert open_batch.lengths.tolist() == [5, 0, 0]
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
    np.testing.assert_array_equal(batch.risks, -batch.returns)
    assert other.sampler.num_updates == 1 and other.open_batches == []


def test_abandoned_tickets_are_handed_out_again_first():
    feeder = TaskFeeder(ERM(SPACE, 4, seed=0))
    issued = [feeder.issue()[0] for _ in range(3)]
    feeder.start(issued[1])
    assert feeder.abandon([issued[2], issued[1], UNTRACKED]) == [1, 2]
    assert feeder.episodes_abandoned == 1 and feeder.tasks_issued == 1
    assert feeder.queued == [1, 2, 3]
    assert [feeder.issue()[0] for _ in range(3)] == [1, 2, 3]
    with pytest.raises(InputDataError, match="abandoned"):
        feeder.abandon([7])


def test_warmup_draws_uniform_batches_and_still_trains_the_sampler():
    sampler = PDTS(SPACE, 4, seed=0, pool_ratio=4, objective="min", gamma=1.0,
                   risk_learner=RiskLearnerConfig.dr(steps_per_update=1))
    feeder = TaskFeeder(sampler, warmup_steps=6, seed=0)
    flags = []
    feeder.add_listener(lambda b: flags.append(b.warmup))
    returns = np.random.default_rng(0).random(16)
    for k in range(16):
        ticket, _ = feeder.issue()
        feeder.start(ticket)
        feeder.finish(ticket, float(returns[k]), 1)
        feeder.count_steps(1)
    assert flags == [True, True, False, False]
    assert sampler.num_updates == 4 and sampler.num_evaluations == 8
    assert feeder.tasks_issued == 16


def test_feeder_rejects_bad_arguments():
    with pytest.raises(InputDataError, match="sampler"):
        TaskFeeder("erm")
    with pytest.raises(InputDataError, match="warmup_steps"):
        TaskFeeder(ERM(SPACE, 2, seed=0), warmup_steps=-1)
    with pytest.raises(InputDataError, match="feeder"):
        SlotTracker(ERM(SPACE, 2, seed=0), 2)
    with pytest.raises(InputDataError, match="num_slots"):
        SlotTracker(TaskFeeder(ERM(SPACE, 2, seed=0)), 0)


def test_slot_tracker_checks_every_start_and_end():
    slots = SlotTracker(TaskFeeder(ERM(SPACE, 4, seed=0)), 2)
    dealt = slots.fill([0, 1])
    assert sorted(dealt) == [0, 1] and slots.deck == [0, 1]
    assert slots.fill([0, 1]) == {}  # full decks are left alone
    with pytest.raises(InputDataError, match="deck held 0"):
        slots.start(0, 1)
    assert slots.start(0, 0) and not slots.start(0, 0)  # the same ticket is the same episode
    assert slots.deck == [None, 1] and slots.running == [True, False]
    with pytest.raises(InputDataError, match="lost track"):
        slots.end(0, 5, 1.0, 1)
    assert slots.end(1, UNTRACKED, 0.0, 3) == []  # an untracked episode ended: nothing to do
    slots.start(1, UNTRACKED)  # slot 1 runs an untracked episode, its deck stays
    assert slots.deck == [None, 1] and slots.running == [True, False]
    assert slots.end(0, 0, 0.5, 2) == [] and slots.running == [False, False]
    slots.fill([0])
    slots.start(0, slots.deck[0])
    assert slots.cut([0]) == [2] and slots.current == [UNTRACKED, UNTRACKED]
    assert sorted(slots.release()) == [1]
    assert slots.deck == [None, None] and slots.feeder.queued[:2] == [1, 2]


@pytest.mark.parametrize("n_slots", [1, 3, 5])
@pytest.mark.parametrize("make", [lambda: ERM(SPACE, 4, seed=0), lambda: DRM(SPACE, 3, seed=1)],
                         ids=["erm4", "drm3"])
def test_simulated_vector_loop_delivers_each_task_to_exactly_one_episode(n_slots, make):
    """Slots with random episode lengths and random cuts, driven as a vector env would."""
    rng = np.random.default_rng(n_slots)
    feeder = TaskFeeder(make())
    judged: list = []
    feeder.add_listener(judged.append)
    slots = SlotTracker(feeder, n_slots)
    left = np.zeros(n_slots, dtype=int)
    level = np.zeros(n_slots)  # the task each slot's "env" runs (taken from its deck)
    ret = np.zeros(n_slots)
    length = np.zeros(n_slots, dtype=int)
    for step in range(300):
        for i in range(n_slots):
            if not slots.running[i]:
                level[i] = slots.fill([i])[i][1][0]
                slots.start(i, slots.deck[i])
                left[i], ret[i], length[i] = rng.integers(1, 5), 0.0, 0
        if step % 37 == 36:  # a masked reset of a random slot cuts its episode
            slots.cut([int(rng.integers(n_slots))])
            continue
        for i in range(n_slots):
            left[i] -= 1
            ret[i] += level[i]
            length[i] += 1
            if left[i] == 0:
                slots.end(i, slots.current[i], ret[i], length[i])
    assert feeder.episodes_abandoned > 0 and len(judged) >= 10
    tickets = np.concatenate([b.tickets for b in judged])
    assert len(set(tickets.tolist())) == len(tickets)
    for batch in judged:  # the return says which task the episode really ran
        np.testing.assert_allclose(batch.returns, batch.tasks[:, 0] * batch.lengths)
        assert (batch.lengths >= 1).all()
    ledger_is_complete(feeder, judged)
