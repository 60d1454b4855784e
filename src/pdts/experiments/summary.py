"""Summaries of per-task metrics: the mean and CVaR_alpha of the worst tail (paper App. A.4)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pdts.metrics import cvar

ALPHAS = (0.5, 0.7, 0.9)


def summarise(per_task: Any, prefix: str, *, higher_is_better: bool) -> dict[str, float]:
    """`{prefix}_mean` and `{prefix}_cvar{alpha}` for alpha in `ALPHAS`.

    The tail is the worst one: the highest values of a loss, the lowest of a return
    (`higher_is_better=True`).
    """
    values = np.asarray(per_task, dtype=np.float64)
    out = {f"{prefix}_mean": float(values.mean())}
    for alpha in ALPHAS:
        out[f"{prefix}_cvar{alpha}"] = cvar(values, alpha, returns=higher_is_better)
    return out


__all__ = ["ALPHAS", "summarise"]
