"""How a run presents itself: the `metadata` block of `result.json` (the result schema).

Every benchmark writes, next to its numbers, the metric's name and direction, the budget unit, the
task space's axis names, and the optional extras (where the selected tasks fell, an
out-of-distribution sweep, whether Pearson diagnostics were logged). Reporting reads only this
block, so it never needs to know a benchmark by name. Runs written before the block existed are
read with generic labels: "metric", "iteration", "task dimension i".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pdts.errors import InputDataError


@dataclass(frozen=True)
class Metric:
    name: str = "metric"
    higher_is_better: bool = False
    split: str = "test"

    @property
    def direction(self) -> str:
        return "higher is better" if self.higher_is_better else "lower is better"


@dataclass(frozen=True)
class OODSweep:
    """The final policy evaluated at task values outside (and inside) the training range."""

    name: str
    values: tuple[float, ...]
    per_value: tuple[float, ...]
    training_range: tuple[float, float] | None = None


@dataclass(frozen=True, eq=False)
class Histogram:
    """Counts of the tasks trained on, binned over two task axes (last training phase)."""

    axes: tuple[int, int]
    counts: np.ndarray  # bins x bins, of the last phase when several were recorded
    extent: tuple[tuple[float, float], tuple[float, float]] | None = None
    phases: int = 1


@dataclass(frozen=True)
class Metadata:
    metric: Metric = field(default_factory=Metric)
    budget_unit: str = "iteration"
    axis_names: tuple[str, ...] = ()
    ood: OODSweep | None = None
    histogram: Histogram | None = None
    pearson: bool = False
    legacy: bool = False  # written before results carried metadata

    def axis_name(self, i: int) -> str:
        return self.axis_names[i] if i < len(self.axis_names) else f"task dimension {i}"


def read_metadata(result: dict[str, Any], metrics: list[dict[str, Any]], source: Path
                  ) -> Metadata:
    """The presentation metadata of one run; `source` names the file in error messages."""
    block = result.get("metadata")
    if block is None:
        return _legacy(result, metrics, source)
    if not isinstance(block, dict):
        raise InputDataError(f"`metadata` in {source} must be an object; got {block!r}")
    try:
        metric = block.get("metric") or {}
        higher = metric.get("higher_is_better", False)
        if not isinstance(higher, bool):
            raise InputDataError(
                f"`metadata.metric.higher_is_better` in {source} must be true or false; "
                f"got {higher!r}")
        names = block.get("axis_names") or (block.get("task_space") or {}).get("names") or ()
        return Metadata(
            metric=Metric(str(metric.get("name", "metric")), higher,
                          str(metric.get("split", "test"))),
            budget_unit=str(block.get("budget_unit") or "iteration"),
            axis_names=tuple(str(n) for n in names),
            ood=_ood(block.get("ood"), source),
            histogram=_histogram(block.get("histogram"), source),
            pearson=bool(block.get("pearson", False)),
        )
    except (AttributeError, TypeError, ValueError) as exc:
        if isinstance(exc, InputDataError):
            raise
        raise InputDataError(
            f"`metadata` in {source} must follow the result schema; reading it failed: {exc}"
        ) from exc


def _ood(block: Any, source: Path) -> OODSweep | None:
    if not block:
        return None
    values = tuple(float(v) for v in block["values"])
    per_value = tuple(float(v) for v in block["per_value"])
    if len(values) != len(per_value):
        raise InputDataError(
            f"`metadata.ood.per_value` in {source} must have one entry per value "
            f"({len(values)}); got {len(per_value)}")
    span = block.get("training_range")
    return OODSweep(str(block.get("name", "task value")), values, per_value,
                    (float(span[0]), float(span[1])) if span else None)


def _histogram(block: Any, source: Path) -> Histogram | None:
    if not block:
        return None
    counts = _last_phase(block["counts"], source)
    extent = block.get("extent")
    axes = tuple(int(a) for a in block.get("axes", (0, 1)))
    return Histogram(
        axes=(axes[0], axes[1]), counts=counts,
        extent=((float(extent[0][0]), float(extent[0][1])),
                (float(extent[1][0]), float(extent[1][1]))) if extent else None,
        phases=1 if np.ndim(block["counts"]) == 2 else len(block["counts"]))


def _last_phase(counts: Any, source: Path) -> np.ndarray:
    array = np.asarray(counts, dtype=float)
    if array.ndim == 3:
        array = array[-1]
    if array.ndim != 2:
        raise InputDataError(
            f"histogram counts in {source} must be bins x bins or phases x bins x bins; "
            f"got shape {array.shape}")
    return array


def _legacy(result: dict[str, Any], metrics: list[dict[str, Any]], source: Path) -> Metadata:
    """Older results: a top-level direction flag and the histogram without its extent."""
    counts = result.get("selected_task_histogram")
    return Metadata(
        metric=Metric(higher_is_better=bool(result.get("higher_is_better", False))),
        histogram=Histogram((0, 1), _last_phase(counts, source),
                            phases=1 if np.ndim(counts) == 2 else len(counts))
        if counts else None,
        pearson=any("pearson" in r for r in metrics if r.get("kind") == "train"),
        legacy=True,
    )


def final_per_task(result: dict[str, Any]) -> list[float] | None:
    """Per-task metric of the final evaluation (older results called it `final_test_per_task`)."""
    values = result.get("final_per_task", result.get("final_test_per_task"))
    return list(values) if values else None


def record(result: dict[str, Any], source: str) -> dict[str, Any] | None:
    """The evaluation record of `source`: "final", or "selected" (the chosen checkpoint)."""
    entry = result.get(source)
    if not entry:
        return None
    return entry.get("metrics", entry) if source == "selected" else entry
