"""Runs seen at an earlier budget point, and a metric averaged over a span of evaluations.

A tree whose runs have different budgets (a seed lengthened later, a grid stopped part-way) can
only be compared point by point: `cut_at` shows each run as it stood at its first evaluation at
or past a budget point, so every table, curve and paired difference of the report is taken
there. RL returns swing between evaluations, so `span_mean` averages a run's evaluations over a
range of budgets, a steadier figure than any single point.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from pdts.errors import InputDataError
from pdts.reporting.load import Run

# what a run measured once, at its end: not true of the run at an earlier point
_END_ONLY = ("ood", "final_per_task", "final_test_per_task", "selected", "timing",
             "selected_task_histogram")


def _evals(run: Run) -> list[dict[str, Any]]:
    return [r for r in run.metrics if r.get("kind") == "eval" and "iteration" in r]


def cut_at(run: Run, at: int) -> Run | None:
    """`run` as it stood at its first evaluation at or past iteration `at`, or None if it has
    none (it ended before `at`, or lost its metrics).

    That evaluation becomes the final record and the budget; the learning curves stop there;
    what the run measured only at its end (the OOD sweep, the per-task finals, the selected
    checkpoint, the compute) is dropped, and `evaluations` is the count the train records had
    reached by then (dropped when they do not say).
    """
    if isinstance(at, bool) or not isinstance(at, (int, np.integer)) or at < 0:
        raise InputDataError(f"`at` must be a budget point (an integer >= 0); got {at!r}")
    reached = [r for r in _evals(run) if r["iteration"] >= at]
    if not reached:
        return None
    final = min(reached, key=lambda r: r["iteration"])
    stop = final["iteration"]
    metrics = [r for r in run.metrics if r.get("iteration", -1) <= stop]
    result = {k: v for k, v in run.result.items() if k not in _END_ONLY}
    result.update(final=final, budget=stop, cut_at=int(at))
    counts = [r["evaluations"] for r in metrics
              if r.get("kind") == "train" and isinstance(r.get("evaluations"), (int, float))]
    if counts:
        result["evaluations"] = counts[-1]
    else:
        result.pop("evaluations", None)
    meta = replace(run.meta, ood=None, histogram=None)
    return replace(run, result=result, metrics=metrics, meta=meta)


def span_mean(run: Run, column: str, start: int) -> float | None:
    """The mean of `column` over the run's evaluations from iteration `start` to its final
    record's iteration (both included); None when none of them logged it."""
    final = run.result.get("final") or {}
    stop = final.get("iteration", float("inf"))
    values = [r[column] for r in _evals(run)
              if start <= r["iteration"] <= stop and isinstance(r.get(column), (int, float))]
    return float(np.mean(values)) if values else None
