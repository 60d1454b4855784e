"""The adaptive-memory model: random-feature models with several half-lives, chosen online."""

import numpy as np
import pytest
import torch

from pdts.errors import InputDataError
from pdts.metrics import pearson
from pdts.risk_models import AdaptiveMemory, RandomFeatureModel, make_risk_model


def _turning(model, updates=45, flip=30, seed=0):
    """Risk rises with x0 for `flip` updates, then falls with it (a learner that has mastered
    the once-hard end), with label noise. Returns the correlation of the model's prediction
    with each batch after the turn, before it trains on it (the samplers' diagnostic)."""
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    after = []
    for i in range(updates):
        x = rng.random((10, 1))
        slope = 1.0 if i < flip else -1.0
        y = slope * x[:, 0] + rng.normal(0, 0.3, 10)
        if i >= flip:
            after.append(pearson(model.predict_mean(x), y))
        model.update(x, y, gen)
    return np.array(after)


def test_a_turning_landscape_switches_it_to_the_short_memory():
    adaptive = AdaptiveMemory(1, half_lives=[256.0, 32.0], seed=0)
    fixed = RandomFeatureModel(1, half_life=256.0, seed=0)
    assert adaptive.half_lives[adaptive.active] == 256.0  # the first listed, until scored
    ours, theirs = _turning(adaptive), _turning(fixed)
    assert adaptive.half_lives[adaptive.active] == 32.0
    # the long memory still predicts the old landscape for a while after the turn
    assert ours.mean() > theirs.mean() + 0.2


def test_one_half_life_is_the_random_feature_model():
    adaptive = AdaptiveMemory(2, half_lives=[128.0], seed=3)
    fixed = RandomFeatureModel(2, half_life=128.0, seed=3)
    rng = np.random.default_rng(1)
    x_pool = rng.random((40, 2))
    for _ in range(12):
        x = rng.random((8, 2))
        y = np.sin(4 * x[:, 0]) + x[:, 1]
        gen_a, gen_b = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
        adaptive.update(x, y, gen_a)
        fixed.update(x, y, gen_b)
        assert torch.equal(adaptive.sample(x_pool, 2, gen_a), fixed.sample(x_pool, 2, gen_b))


@pytest.mark.parametrize("seed", [None, 4, "sampler"])
def test_every_memory_shares_one_basis(seed):
    if seed == "sampler":  # a sampler hands its model a SeedSequence stream
        import pdts
        space = pdts.Box([0, 0], [1, 1])
        model = pdts.make_sampler("pdts", space, batch_size=4, seed=0,
                                  risk_model="adaptive_memory").model
    else:
        model = AdaptiveMemory(2, seed=seed)
    omegas = [m.features.omega for m in model.models]
    assert len(omegas) == 3 and all(np.array_equal(o, omegas[0]) for o in omegas)


def test_a_restored_model_continues_exactly_and_a_bad_state_changes_nothing():
    model = AdaptiveMemory(1, half_lives=[256.0, 32.0], seed=0)
    _turning(model, updates=40)
    state = model.state_dict()
    copy = AdaptiveMemory(1, half_lives=[256.0, 32.0], seed=7)
    copy.load_state_dict(state)
    x = np.linspace(0, 1, 9)[:, None]
    for m in (model, copy):
        m.update(x, x[:, 0], torch.Generator().manual_seed(1))
    assert copy.active == model.active
    assert torch.equal(model.sample(x, 3, torch.Generator().manual_seed(2)),
                       copy.sample(x, 3, torch.Generator().manual_seed(2)))
    before = copy.state_dict()
    broken = {**state, "models": state["models"][:1]}
    with pytest.raises(InputDataError, match="2 memories"):
        copy.load_state_dict(broken)
    with pytest.raises(InputDataError, match="2 memories"):
        copy.load_state_dict({**state, "active": "one"})
    bad_sub = {**state, "models": [state["models"][0], {**state["models"][1], "dim": 3}]}
    with pytest.raises(InputDataError):
        copy.load_state_dict(bad_sub)
    after = copy.state_dict()
    assert after["active"] == before["active"] and np.array_equal(after["scores"],
                                                                  before["scores"])
    assert np.array_equal(after["models"][1]["s_pp"], before["models"][1]["s_pp"])


@pytest.mark.parametrize("settings, word", [({"half_lives": []}, "half_lives"),
                                            ({"half_lives": [64, -1]}, "half_lives"),
                                            ({"half_lives": "64"}, "half_lives"),
                                            ({"score_half_life": 0}, "score_half_life")])
def test_bad_settings_name_the_argument(settings, word):
    with pytest.raises(InputDataError, match=word):
        make_risk_model("adaptive_memory", 2, **settings)
