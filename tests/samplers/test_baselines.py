"""The model-free baselines' own behaviour (the conformance suite covers the shared contract)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pdts


@settings(max_examples=30, deadline=None)
@given(batch=st.integers(1, 40), dim=st.integers(1, 5), seed=st.integers(0, 2**31))
def test_stratified_batches_hold_one_task_per_stratum_on_every_axis(batch, dim, seed):
    low, high = -np.arange(1, dim + 1.0), np.arange(1, dim + 1.0) ** 2
    space = pdts.Box(low, high)
    sampler = pdts.make_sampler("stratified", space, batch_size=batch, seed=seed)
    for _ in range(3):
        tasks = sampler.sample()
        assert tasks.shape == (batch, dim) and space.contains(tasks).all()
        strata = np.minimum((space.to_unit(tasks) * batch).astype(int), batch - 1)
        for axis in range(dim):
            assert sorted(strata[:, axis]) == list(range(batch))


def test_stratified_tasks_are_uniform_on_their_own():
    """Each coordinate of a stratified task is uniform (same training distribution as ERM):
    the first task of many 8-task batches fills 10 bins evenly."""
    sampler = pdts.make_sampler("stratified", pdts.Box([0.0], [1.0]), batch_size=8, seed=0)
    first = np.array([sampler.sample()[0, 0] for _ in range(4000)])
    counts = np.histogram(first, bins=10, range=(0, 1))[0]
    assert counts.min() > 330 and counts.max() < 470  # 400 expected, about 6 s.d. either way


@pytest.mark.parametrize("rows,batch", [(20, 8), (5, 8)])
def test_stratified_batches_of_a_finite_space_repeat_a_task_only_when_they_must(rows, batch):
    space = pdts.FiniteSpace(np.arange(float(rows))[:, None])
    tasks = pdts.make_sampler("stratified", space, batch_size=batch, seed=1).sample()
    assert tasks.shape == (batch, 1) and space.contains(tasks).all()
    assert len(np.unique(tasks)) == min(rows, batch)
