"""`UpdateSchedule`: gradient steps follow the transitions that entered the replay buffer."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

from pdts.errors import InputDataError  # noqa: E402
from pdts.integrations.sb3 import UpdateSchedule  # noqa: E402


def test_sb3s_own_rate_when_every_transition_enters_at_once():
    schedule = UpdateSchedule(learning_starts=6)
    schedule.configure(gradient_steps=1, learning_starts=0, steps_per_rollout=3)
    steps = [schedule.due(3 * k, 3 * k) for k in range(1, 7)]
    # nothing while fewer than 6 are stored (and no debt for those), then 1 per 3 transitions
    assert steps == [0, 1, 1, 1, 1, 1]


def test_fractions_carry_over_and_bursts_get_their_share():
    schedule = UpdateSchedule(learning_starts=0, updates_per_transition=0.25)
    assert [schedule.due(c, c) for c in (1, 2, 3, 4, 5)] == [0, 0, 0, 1, 0]
    assert schedule.due(25, 25) == 5  # 20 transitions arrive at once: 5 updates
    state = schedule.state_dict()
    other = UpdateSchedule(updates_per_transition=0.25)
    other.load_state_dict(state)
    assert other.due(29, 29) == schedule.due(29, 29) == 1


def test_minus_one_means_one_per_transition_and_episodes_keep_sb3s_steps():
    every = UpdateSchedule()
    every.configure(gradient_steps=-1, learning_starts=2, steps_per_rollout=4)
    assert every.learning_starts == 2 and every.due(4, 4) == 4
    episodes = UpdateSchedule()
    episodes.configure(gradient_steps=7, learning_starts=0, steps_per_rollout=None)
    assert episodes.due(30, 30) == 7 and episodes.due(31, 31) == 7
    first = UpdateSchedule()
    first.configure(gradient_steps=3, learning_starts=0, steps_per_rollout=3)
    first.configure(gradient_steps=0, learning_starts=0, steps_per_rollout=3)  # the callback's 0
    assert first.base_gradient_steps == 3 and first.due(3, 3) == 3


def test_schedule_argument_errors():
    with pytest.raises(InputDataError, match="learning_starts"):
        UpdateSchedule(learning_starts=1.5)
    with pytest.raises(InputDataError, match="updates_per_transition"):
        UpdateSchedule(updates_per_transition=float("nan"))
