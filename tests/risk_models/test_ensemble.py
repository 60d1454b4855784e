import io

import numpy as np
import pytest
import torch

import pdts
from pdts.errors import InputDataError
from pdts.risk_models.ensemble import DeepEnsemble


@pytest.fixture(autouse=True)
def _one_thread():
    # these networks are tiny: on a busy machine, intra-op threads only wait on each other
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _surface(u):
    return np.sin(3 * u[:, 0]) + 2 * (u[:, 1] - 0.3) ** 2


def _train(model, updates, truth=_surface, *, seed=1, scale=1.0, offset=0.0, batch=16):
    rng, gen = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    for _ in range(updates):
        x = rng.random((batch, 2))
        model.update(x, offset + scale * (truth(x) + 0.05 * rng.standard_normal(batch)), gen)
    return gen


HELD_OUT = np.random.default_rng(123).random((400, 2))


def test_posterior_mean_tracks_the_truth():
    model = DeepEnsemble(2, seed=0)
    gen = _train(model, 40)
    mean, std = model.predict(HELD_OUT, gen)
    assert pdts.pearson(mean, _surface(HELD_OUT)) > 0.9  # measured 0.99
    assert np.all(std > 0)


def test_an_untrained_ensemble_does_not_rank():
    mean, _ = DeepEnsemble(2, seed=0).predict(HELD_OUT, torch.Generator())
    assert abs(pdts.pearson(mean, _surface(HELD_OUT))) < 0.8


def test_predictions_follow_a_change_of_truth_within_the_half_life():
    half_life, flipped = 128, (lambda u: -_surface(u))
    models = {"forgets": DeepEnsemble(2, window=2048, half_life=half_life, seed=0),
              "stale": DeepEnsemble(2, window=2048, half_life=100 * half_life, seed=0)}
    for model in models.values():
        _train(model, 25)
        # three half-lives of evaluations under the new truth (7/8 of the weight)
        _train(model, 3 * half_life // 16, flipped, seed=2)
    follows = {k: pdts.pearson(m.predict(HELD_OUT, None)[0], flipped(HELD_OUT))
               for k, m in models.items()}
    # the networks lag the weights by their finite Adam steps: measured 0.64-0.68 (about 0.5
    # after two half-lives); the same evidence without forgetting does not overturn the past
    assert follows["forgets"] > 0.5 and follows["stale"] < 0.0


def test_rows_are_members_cycling_and_draw_nothing():
    model = DeepEnsemble(2, members=3, seed=0)
    _train(model, 3)
    gen = torch.Generator().manual_seed(0)
    state = gen.get_state()
    draws = model.sample(HELD_OUT, 7, gen)
    assert torch.equal(gen.get_state(), state)
    assert draws.shape == (7, len(HELD_OUT))
    assert torch.equal(draws[:3], draws[3:6]) and torch.equal(draws[0], draws[6])
    assert not torch.equal(draws[0], draws[1])
    mean, std = model.predict(HELD_OUT, gen)
    np.testing.assert_allclose(mean, draws[:3].mean(0).numpy())
    np.testing.assert_allclose(std, draws[:3].std(0).numpy())


def test_state_round_trip_gives_identical_draws_and_training():
    model = DeepEnsemble(2, members=3, window=40, seed=0)
    _train(model, 5)
    buffer = io.BytesIO()
    torch.save(model.state_dict(), buffer)
    buffer.seek(0)
    other = DeepEnsemble(2, members=3, window=40, seed=1)
    other.load_state_dict(torch.load(buffer, weights_only=False))
    for step in range(2):
        assert torch.equal(model.sample(HELD_OUT, 3, torch.Generator()),
                           other.sample(HELD_OUT, 3, torch.Generator()))
        x = HELD_OUT[step * 9:step * 9 + 9]
        assert model.update(x, _surface(x), torch.Generator().manual_seed(step)) == \
            other.update(x, _surface(x), torch.Generator().manual_seed(step))
    assert torch.equal(model.sample(HELD_OUT, 3, torch.Generator()),
                       other.sample(HELD_OUT, 3, torch.Generator()))


def test_same_seed_same_model_and_no_global_rng():
    torch_state, numpy_state = torch.random.get_rng_state(), np.random.get_state()[1].copy()
    a, b, c = DeepEnsemble(2, seed=4), DeepEnsemble(2, seed=4), DeepEnsemble(2, seed=5)
    _train(a, 2)
    _train(b, 2)
    assert torch.equal(a.sample(HELD_OUT, 5, None), b.sample(HELD_OUT, 5, None))
    assert not torch.equal(a.sample(HELD_OUT, 5, None), c.sample(HELD_OUT, 5, None))
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    np.testing.assert_array_equal(np.random.get_state()[1], numpy_state)


CORRUPTIONS = ("not a dict", "missing key", "other model", "other settings", "param shape",
               "param nan", "param count", "optimizer junk", "optimizer lr", "replay too long",
               "replay dtype", "replay future", "replay ragged", "bad counter")


def _corrupt(state, case):
    params, (rx, ry, rt) = state["params"], state["replay"]
    nan = params[0].clone()
    nan[0, 0, 0] = float("nan")
    optimizer_lr = {**state["optimizer"], "param_groups": [
        {**g, "lr": 1.0} for g in state["optimizer"]["param_groups"]]}
    long_x = torch.zeros(41, 2)
    return {
        "not a dict": None,
        "missing key": {k: v for k, v in state.items() if k != "replay"},
        "other model": {**state, "model": "per_item"},
        "other settings": {**state, "settings": {**state["settings"], "hidden": 8}},
        "param shape": {**state, "params": [params[0][:, :1]] + params[1:]},
        "param nan": {**state, "params": [nan] + params[1:]},
        "param count": {**state, "params": params[:-1]},
        "optimizer junk": {**state, "optimizer": {"state": {}, "param_groups": "x"}},
        "optimizer lr": {**state, "optimizer": optimizer_lr},
        "replay too long": {**state, "replay": [long_x, torch.zeros(41, dtype=torch.float64),
                                                torch.zeros(41, dtype=torch.float64)]},
        "replay dtype": {**state, "replay": [rx.double(), ry, rt]},
        "replay future": {**state, "replay": [rx, ry, rt + 1e6]},
        "replay ragged": {**state, "replay": [rx, ry[:-1], rt]},
        "bad counter": {**state, "evaluations": 1.5},
    }[case]


@pytest.mark.parametrize("case", CORRUPTIONS)
def test_corrupted_state_raises_and_leaves_the_model_intact(case):
    model = DeepEnsemble(2, members=2, window=40, seed=0)
    _train(model, 3)
    before = model.state_dict()
    draws = model.sample(HELD_OUT, 2, None)
    with pytest.raises(InputDataError):
        model.load_state_dict(_corrupt(model.state_dict(), case))
    assert torch.equal(model.sample(HELD_OUT, 2, None), draws)
    assert str(model.optimizer.state_dict()) == str(before["optimizer"])


@pytest.mark.parametrize("scale,offset", [(1e-3, 0.0), (1e3, 1e4)])
def test_label_scale_does_not_matter(scale, offset):
    reference, scaled = DeepEnsemble(2, seed=0), DeepEnsemble(2, seed=0)
    _train(reference, 5)
    _train(scaled, 5, scale=scale, offset=offset)
    a = reference.sample(HELD_OUT, 5, None)
    b = scaled.sample(HELD_OUT, 5, None)
    torch.testing.assert_close(a, b, atol=1e-3, rtol=0)


def test_degenerate_inputs_give_finite_outputs():
    gen = torch.Generator().manual_seed(0)
    single = DeepEnsemble(2, seed=0)
    single.update([[0.5, 0.5]], [7.0], gen)
    assert torch.isfinite(single.sample([[0.5, 0.5]], 1, gen)).all()
    constant = DeepEnsemble(2, seed=0)
    for _ in range(3):
        constant.update(HELD_OUT[:20], np.full(20, 3.0), gen)
    mean, std = constant.predict(HELD_OUT, gen)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(std))
    absurd = DeepEnsemble(2, seed=0)
    _train(absurd, 20)
    absurd.update(HELD_OUT[:1], [1e12], gen)
    assert pdts.pearson(absurd.predict(HELD_OUT, gen)[0], _surface(HELD_OUT)) > 0.7


@pytest.mark.parametrize("call", [
    lambda m: m.update(np.zeros((2, 3)), [1.0, 2.0], None),
    lambda m: m.update(np.zeros((2, 2)), [1.0], None),
    lambda m: m.update(np.zeros((1, 2)), [np.nan], None),
    lambda m: m.sample(np.zeros((0, 2)), 1, None),
    lambda m: m.sample(np.zeros((2, 2)), 0, None),
])
def test_bad_inputs_raise(call):
    with pytest.raises(InputDataError):
        call(DeepEnsemble(2, seed=0))


@pytest.mark.parametrize("settings", [
    {"members": 0}, {"hidden": 1.5}, {"window": 0}, {"half_life": 0}, {"lr": -1.0},
    {"batch_size": 0}, {"clip": 0}, {"weight_decay": -1.0},
])
def test_bad_settings_raise(settings):
    with pytest.raises(InputDataError):
        DeepEnsemble(2, **settings)
