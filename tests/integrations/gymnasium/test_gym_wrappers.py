"""`TaskConditionedWrapper` and `TaskSlotWrapper`: tasks only at reset, tickets in `info`."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from pdts.errors import InputDataError  # noqa: E402
from pdts.integrations.gymnasium import (  # noqa: E402
    DONE_KEY,
    LENGTH_KEY,
    RETURN_KEY,
    TICKET_KEY,
    TaskConditionedWrapper,
    TaskSlotWrapper,
    check_task_slots,
    task_env_fns,
)


def test_task_conditioned_wrapper_applies_tasks_only_at_reset(make_toy):
    env = make_toy()
    assert env.task is None
    _, info = env.reset(seed=0)
    assert "task" not in info  # no default given: the task is unknown until one is given
    obs, info = env.reset(seed=0, options={"task": [0.25]})
    assert info["task"].tolist() == [0.25] and obs[0] == pytest.approx(0.25)
    env.set_task([0.75])  # mid-episode: pending, the running episode keeps 0.25
    _, reward, _, _, info = env.step(np.zeros(1))
    assert reward == pytest.approx(0.25) and info["task"].tolist() == [0.25]
    _, info = env.reset()
    assert info["task"].tolist() == [0.75] and env.task.tolist() == [0.75]
    _, info = env.reset()  # sticky
    assert info["task"].tolist() == [0.75]
    env.set_task([0.1])
    _, info = env.reset(options={"task": [0.9]})  # options win over a pending task ...
    assert info["task"].tolist() == [0.9]
    _, info = env.reset()  # ... which was dropped
    assert info["task"].tolist() == [0.9]
    with pytest.raises(InputDataError, match="task space"):
        env.reset(options={"task": [1.5]})
    with pytest.raises(InputDataError, match="one task"):
        env.set_task([[0.1], [0.2]])


def test_task_conditioned_wrapper_arguments(toy_env_cls, toy_space):
    with pytest.raises(InputDataError, match="set_taks"):
        TaskConditionedWrapper(toy_env_cls(), task_space=toy_space, set_task="set_taks")
    with pytest.raises(InputDataError, match="TaskSpace"):
        TaskConditionedWrapper(toy_env_cls())  # no space given, none on the env
    seen = []
    env = TaskConditionedWrapper(toy_env_cls(), task_space=toy_space, default_task=[0.5],
                                 set_task=lambda base, task: seen.append((base, task.tolist())))
    _, info = env.reset(seed=0)
    assert info["task"].tolist() == [0.5] and seen == []  # the default is the env's own
    env.reset(options={"task": [0.2]})
    assert seen == [(env.unwrapped, [0.2])]


def test_slot_wrapper_runs_the_deck_task_and_reports_the_episode(make_toy):
    env = TaskSlotWrapper(make_toy(max_len=3))
    env.pdts_set_deck(4, [0.5])
    _, info = env.reset(seed=1)
    assert info[TICKET_KEY] == 4 and env.pdts_current_ticket() == 4
    assert env.pdts_swap_deck(5, [0.25]) == 4  # the next task goes on deck, this one runs on
    total, done, steps = 0.0, False, 0
    while not done:
        _, reward, terminated, truncated, info = env.step(np.zeros(1))
        total, steps, done = total + reward, steps + 1, terminated or truncated
        assert info[TICKET_KEY] == 4 and env.pdts_episode_length() == steps
        assert info["task"].tolist() == [0.5]
    assert info[DONE_KEY] == 4 and info[LENGTH_KEY] == steps
    assert info[RETURN_KEY] == pytest.approx(total) == pytest.approx(0.5 * steps)
    _, info = env.reset()
    assert info[TICKET_KEY] == 5 and info["task"].tolist() == [0.25]
    _, info = env.reset(options={"task": [0.75]})  # an explicit task runs untracked
    assert info[TICKET_KEY] == -1 and env.pdts_deck is None


def test_pdts_envs_work_with_the_slot_wrapper():
    pytest.importorskip("Box2D")
    import pdts.envs  # noqa: F401  (registers the ids)

    env = TaskSlotWrapper(gymnasium.make("pdts/LunarLanderDR-v0"))
    env.pdts_deck = (7, [9.0])
    _, info = env.reset(seed=0)
    assert info[TICKET_KEY] == 7 and info["task"].tolist() == [9.0]
    assert env.unwrapped.main_engine_power == 9.0
    _, info = env.reset(seed=0)  # empty deck: untracked, task kept
    assert info[TICKET_KEY] == -1 and info["task"].tolist() == [9.0]
    env.close()


def test_slot_wrapper_rejects_an_env_that_ignores_the_task(toy_env_cls):
    env = TaskSlotWrapper(toy_env_cls())  # no TaskConditionedWrapper: options["task"] ignored
    env.pdts_set_deck(0, [0.3])
    with pytest.raises(InputDataError, match="info\\['task'\\]"):
        env.reset(seed=0)


def test_check_task_slots_and_env_fns(make_toy):
    venv = gymnasium.vector.SyncVectorEnv([make_toy, make_toy])
    with pytest.raises(InputDataError, match="TaskSlotWrapper"):
        check_task_slots(venv.get_attr)
    slotted = gymnasium.vector.SyncVectorEnv(task_env_fns(make_toy, 2))
    check_task_slots(slotted.get_attr)
    with pytest.raises(InputDataError, match="make_env"):
        task_env_fns("not callable", 2)


def test_wrapped_toy_env_passes_gymnasiums_env_checker(make_toy):
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "wrapped env" and unbounded-Box advice
        check_env(TaskSlotWrapper(make_toy()), skip_render_check=True)
