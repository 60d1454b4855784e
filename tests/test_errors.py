"""Every bad input at a public entry point raises a clear error naming the argument."""

import numpy as np
import pytest
import torch

import pdts

SPACE = pdts.Box([0.0, 0.0], [1.0, 2.0], names=["a", "b"])


@pytest.mark.parametrize("call, match", [
    (lambda: pdts.Box([1.0, 0.0], [1.0, 1.0]), r"`low` must be < `high`.*low\[0\]=1.0"),
    (lambda: pdts.Box([0.0, 0.0], [1.0]), "`high` must have the same shape"),
    (lambda: pdts.Box([0.0], [np.nan]), "`high` must be finite"),
    (lambda: pdts.Box([0.0], [1.0], names=["a", "b"]), "`names` must have one entry"),
    (lambda: pdts.Box(["x"], [1.0]), "`low` must be numeric"),
    (lambda: pdts.Box([0.0, 0.0], [1.0, 1.0], names="ab"),
     r"`names` must be a sequence of 2 names; got the string 'ab'"),
    (lambda: pdts.Box([0.0], [1.0], names=[3]), "`names` must hold non-empty strings"),
    (lambda: pdts.FiniteSpace([[0.0, 1.0], [2.0, 3.0], [0.0, 1.0]]),
     r"`tasks` must hold distinct rows.*row 2 repeats row 0"),
    (lambda: pdts.FiniteSpace([[0.0], [-0.0]]), r"row 1 repeats row 0"),
    (lambda: pdts.IndexedSpace([3, 1, 3]), r"`ids` must be distinct; got id 3"),
    (lambda: pdts.IndexedSpace([0.5, 1.0]), r"`ids` must be whole numbers.*ids\[0\] = 0.5"),
    (lambda: pdts.IndexedSpace(0), r"`ids` must be an integer >= 1; got 0"),
    (lambda: pdts.IndexedSpace(3, features=np.ones((2, 2))),
     r"`features` must have shape \(3, f\)"),
    (lambda: pdts.make_sampler("pdts", SPACE, batch_size=32, pool_size=16),
     r"batch_size` must be <= pool_size; got 32 > 16"),
    (lambda: pdts.make_sampler("pdtss", SPACE, batch_size=4), r"must be one of \['erm'"),
    (lambda: pdts.make_sampler("pdts", SPACE, batch_size=4, gama=1.0), r"unknown \['gama'\]"),
    (lambda: pdts.make_sampler("erm", SPACE, batch_size=0), "`batch_size` must be an integer >= 1"),
    (lambda: pdts.make_sampler("drm", SPACE, batch_size=4, alpha=1.0),
     r"`alpha` must be a finite number in \[0, 1\); got 1.0"),
    (lambda: pdts.make_sampler("gdrm", SPACE, batch_size=4, eta=np.inf), "`eta` must be a finite"),
    (lambda: pdts.make_sampler("pdts", SPACE, batch_size=4, gamma=-1.0), "`gamma` must be"),
    (lambda: pdts.make_sampler("pdts", SPACE, batch_size=4, objective="max"), "`objective`"),
    (lambda: pdts.make_sampler("mpts", SPACE, batch_size=4, risk_learner={"lr": -1}), "`lr`"),
    (lambda: pdts.make_sampler("erm", SPACE, batch_size=4, seed=-3), "`seed` must be"),
    (lambda: pdts.make_sampler("erm", [0, 1], batch_size=4), "`space` must be a pdts TaskSpace"),
    (lambda: pdts.cvar([1.0, 2.0], 1.0), r"`alpha` must be a finite number in \[0, 1\); got 1.0"),
    (lambda: pdts.cvar([1.0, 2.0], -0.1), r"`alpha` must be a finite number in \[0, 1\)"),
    (lambda: pdts.cvar([1.0, 2.0], True), r"`alpha` must be a finite number in \[0, 1\); got True"),
    (lambda: pdts.cvar([1.0, 2.0], "0.5"), r"`alpha` must be a finite number"),
    (lambda: pdts.cvar([1.0, np.inf], 0.5), "`values` must be finite"),
    (lambda: pdts.cvar([], 0.5), "`values` must hold at least one value"),
    (lambda: pdts.select_diverse(np.zeros((4, 2)), np.zeros(4), 5, 1.0),
     r"`k` must be <= the number of points; got 5 > 4"),
    (lambda: pdts.select_diverse(np.zeros((4, 2)), np.zeros(3), 2, 1.0), "`scores` must have"),
    (lambda: pdts.select_diverse(np.zeros((4, 2)), np.zeros(4), 2, 1.0, objective="x"),
     "`objective` must be one of"),
    (lambda: pdts.select_diverse(np.zeros((4, 2)), np.zeros(4), 2, 1.0, score_scale=np.nan),
     "`score_scale` must be a finite number >= 0; got nan"),
    (lambda: pdts.select_diverse(np.zeros((4, 2)), np.zeros(4), 2, 1.0, score_scale=-0.5),
     "`score_scale` must be a finite number >= 0; got -0.5"),
    (lambda: pdts.Diverse(1.0, score_scale=-1.0), "`score_scale` must be a finite number >= 0"),
    (lambda: pdts.pearson([1.0, 2.0], [1.0]), "`actual` must have the same length"),
])
def test_construction_errors(call, match):
    with pytest.raises(pdts.PDTSError, match=match):
        call()


@pytest.mark.parametrize("name", pdts.available_samplers())
def test_update_rejects_bad_batches(name):
    sampler = pdts.make_sampler(name, SPACE, batch_size=4, seed=0)
    tasks = sampler.sample()
    n = tasks.shape[0]
    with pytest.raises(pdts.InputDataError, match=r"`risks` must be finite; got 1 NaN/inf"):
        sampler.update(tasks, np.r_[np.ones(n - 1), np.nan])
    with pytest.raises(pdts.InputDataError, match=r"`risks` must have shape \(%d,\)" % n):
        sampler.update(tasks, np.ones(n + 1))
    with pytest.raises(pdts.InputDataError, match=r"`tasks` must have shape \(n, 2\)"):
        sampler.update(tasks[:, :1], np.ones(n))
    outside = tasks.copy()
    outside[1, 1] = 5.0
    with pytest.raises(pdts.InputDataError, match=r"`tasks` must lie in the task space.*row 1"):
        sampler.update(outside, np.ones(n))
    with pytest.raises(pdts.InputDataError, match="`tasks` must be finite"):
        sampler.update(np.full_like(tasks, np.inf), np.ones(n))
    # lists and tensors are accepted
    sampler.update(tasks.tolist(), torch.ones(n))


def test_load_state_dict_rejects_another_sampler():
    a = pdts.make_sampler("erm", SPACE, batch_size=4, seed=0)
    b = pdts.make_sampler("pdts", SPACE, batch_size=4, seed=0)
    with pytest.raises(pdts.InputDataError, match=r"`state\['sampler'\]` must be 'pdts'"):
        b.load_state_dict(a.state_dict())


def test_errors_are_also_builtin_types():
    with pytest.raises(ValueError):
        pdts.cvar([1.0], 2.0)
    with pytest.raises(KeyError):
        pdts.make_sampler("nope", SPACE, batch_size=2)
