import numpy as np
import pytest

import pdts
from pdts.testing import check_sampler


@pytest.mark.parametrize("name", pdts.available_samplers())
@pytest.mark.parametrize("space", [
    pdts.Box([0.1, 0.0], [5.0, np.pi], names=["amplitude", "phase"]),
    pdts.Box([4.0], [20.0]),
    pdts.FiniteSpace(np.random.default_rng(0).random((40, 3))),
], ids=["box2d", "box1d", "finite3d"])
def test_every_sampler_conforms(name, space):
    check_sampler(lambda seed: pdts.make_sampler(name, space, batch_size=8, seed=seed))


def test_check_sampler_catches_a_broken_sampler():
    class Forgetful(pdts.ERM):
        name = "erm"

        def load_state_dict(self, state):  # drops the RNG state: must be caught
            self.num_evaluations = state["num_evaluations"]
            self.num_updates = state["num_updates"]

    space = pdts.Box([0.0], [1.0])
    with pytest.raises(AssertionError, match="restored"):
        check_sampler(lambda seed: Forgetful(space, 4, seed=seed))


def test_check_sampler_catches_a_half_restoring_load():
    class HalfRestoring(pdts.ERM):
        name = "erm"

        def load_state_dict(self, state):  # counters first, validation after: must be caught
            self.num_updates = 99
            super().load_state_dict(state)

    space = pdts.Box([0.0], [1.0])
    with pytest.raises(AssertionError, match="rejected state .* changed the sampler"):
        check_sampler(lambda seed: HalfRestoring(space, 4, seed=seed))


def test_check_sampler_catches_an_empty_batch_that_counts():
    class CountsEmpty(pdts.ERM):
        name = "erm"

        def update(self, tasks, risks):
            weights = super().update(tasks, risks)
            if len(weights) == 0:
                self.num_updates += 1
            return weights

    space = pdts.Box([0.0], [1.0])
    with pytest.raises(AssertionError, match="empty batch changed"):
        check_sampler(lambda seed: CountsEmpty(space, 4, seed=seed))
