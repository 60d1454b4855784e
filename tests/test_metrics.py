import numpy as np
import pytest

import pdts
from pdts.metrics import tail_size


def test_cvar_hand_computed():
    losses = [5.0, 1.0, 4.0, 2.0, 3.0, 10.0, 0.0, 7.0, 6.0, 8.0]  # 10 values
    assert pdts.cvar(losses, 0.9) == 10.0                   # worst 1
    assert pdts.cvar(losses, 0.7) == pytest.approx(25 / 3)  # worst 3: 10, 8, 7
    assert pdts.cvar(losses, 0.5) == pytest.approx(7.2)     # 10, 8, 7, 6, 5
    assert pdts.cvar(losses, 0.5, returns=True) == pytest.approx(2.0)  # 0..4
    assert pdts.cvar(losses, 0.01) == pytest.approx(46 / 9)  # floor(9.9) = 9: all but the 0


def test_floor_convention_and_minimum_one():
    assert tail_size(1000, 0.9) == 100
    assert tail_size(7, 0.5) == 3    # floor(3.5)
    assert tail_size(5, 0.9) == 1    # floor(0.5) = 0 -> at least one
    assert pdts.cvar([3.0, 1.0, 2.0], 0.99) == 3.0


def test_cvar_accepts_torch_and_is_monotone_in_alpha():
    import torch

    values = torch.randn(200, generator=torch.Generator().manual_seed(0))
    levels = [pdts.cvar(values, a) for a in (0.1, 0.5, 0.7, 0.9)]
    assert levels == sorted(levels)


def test_pearson():
    x = np.arange(10.0)
    assert pdts.pearson(x, 2 * x + 1) == pytest.approx(1.0)
    assert pdts.pearson(x, -x) == pytest.approx(-1.0)
    assert np.isnan(pdts.pearson(x, np.ones(10)))


def test_cvar_at_alpha_zero_is_the_mean_and_numpy_alphas_work():
    losses = [5.0, 1.0, 4.0, 2.0, 3.0]
    assert pdts.cvar(losses, 0) == pdts.cvar(losses, 0.0) == pytest.approx(3.0)
    assert pdts.cvar(losses, 0.0, returns=True) == pytest.approx(3.0)
    assert pdts.cvar(losses, np.float32(0.6)) == pdts.cvar(losses, 0.6) == pytest.approx(4.5)
    assert pdts.cvar(losses, np.float64(0.6)) == pytest.approx(4.5)
