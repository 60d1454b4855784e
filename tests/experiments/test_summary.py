"""One summary for every benchmark: mean and CVaR of the worst tail, in the metric's direction."""

import numpy as np
import pytest

from pdts.experiments import ALPHAS, summarise
from pdts.metrics import cvar


def test_losses_use_the_upper_tail_and_returns_the_lower():
    values = np.arange(10.0)
    losses = summarise(values, "test", higher_is_better=False)
    returns = summarise(values, "test", higher_is_better=True)
    assert losses["test_mean"] == returns["test_mean"] == pytest.approx(4.5)
    assert losses["test_cvar0.9"] == 9.0 and returns["test_cvar0.9"] == 0.0
    for alpha in ALPHAS:
        assert losses[f"test_cvar{alpha}"] == cvar(values, alpha)
        assert returns[f"test_cvar{alpha}"] == cvar(values, alpha, returns=True)
    assert set(summarise(values, "val", higher_is_better=False)) == {
        "val_mean", *(f"val_cvar{a}" for a in ALPHAS)}
