"""Pictures for the docs: a family's true risk map and where each method's picks fall.

One figure per family, one column per method. Top row: the base risk `r0` with every task the
method evaluated in one seed (black: trained on, grey: evaluated but weight 0, as DRM's better
half). Bottom row: the true risk after training on those picks, on the same colour scale, so a
method that left a hard region untouched shows it still bright. Box families are drawn on the
unit square of their `plot_dims` (other identifiers at 0.5: the risk and the learner ignore them
in `sparse_8d`); a finite pool is a scatter of its items on two feature axes (bare ids: id
against risk), the ring size counting how often each item was trained on. Needs matplotlib (the `bench` extra).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pdts.errors import MissingDependencyError
from pdts.landscapes.families import Family
from pdts.landscapes.learner import SimulatedLearner

GRID = 120


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise MissingDependencyError(
            "landscape plots need matplotlib: pip install 'pdts[bench]'") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid_tasks(family: Family) -> tuple[np.ndarray, np.ndarray]:
    axis = np.linspace(0.0, 1.0, GRID)
    u, v = np.meshgrid(axis, axis, indexing="xy")
    unit = np.full((u.size, family.space.dim), 0.5)
    i, j = family.plot_dims
    unit[:, i], unit[:, j] = u.ravel(), v.ravel()
    return family.space.from_unit(unit), axis


def plot_family(family: Family, runs: dict[str, tuple[np.ndarray, np.ndarray]], path: Any, *,
                budget: int | None = None, batch_size: int | None = None) -> Path:
    """Draw `family` with each label's `(picks, weights)` (from `run_landscape(...,
    record_picks=True)`); returns the PNG path written."""
    plt = _pyplot()
    labels = list(runs)
    columns = max(1, len(labels))
    fig, axes = plt.subplots(2, columns, figsize=(2.6 * columns + 0.8, 5.4), squeeze=False,
                             constrained_layout=True)
    i, j = family.plot_dims
    names = family.axis_names
    strip = False  # bare ids: one unit coordinate, so the risk itself is the vertical axis
    if family.is_finite:
        points = family.heldout
        unit_points = family.space.to_unit(points)
        strip = unit_points.shape[1] == 1
        if strip:
            i, j, names = 0, 0, (names[0], "risk")
        base = family.base_risk(points)
    else:
        points, axis = _grid_tasks(family)
        base = family.base_risk(points)
    vmax = float(base.max())
    image = None
    for col, label in enumerate(labels):
        picks, weights = runs[label]
        learner = SimulatedLearner(family)
        learner.train(picks, weights)
        final = learner.risk(points)
        unit_picks = family.space.to_unit(picks)
        if family.is_finite:
            item = {r.tobytes(): k for k, r in enumerate(points)}
            counts = np.zeros(points.shape[0])
            for r in np.ascontiguousarray(picks[weights > 0]):
                counts[item[r.tobytes()]] += 1
        for row, values in enumerate((base, final)):
            ax = axes[row][col]
            if family.is_finite:
                xs = unit_points[:, i]
                ys = values / (1.05 * vmax) if strip else unit_points[:, j]
                image = ax.scatter(xs, ys, c=values, s=9 if not strip else 3, cmap="magma",
                                   vmin=0.0, vmax=vmax)
                if row == 0:
                    hit = counts > 0
                    ax.scatter(xs[hit], ys[hit],
                               s=4 + 60 * counts[hit] / counts.max(), facecolors="none",
                               edgecolors="tab:cyan", linewidths=0.6)
            else:
                image = ax.imshow(values.reshape(GRID, GRID), origin="lower",
                                  extent=(0, 1, 0, 1), cmap="magma", vmin=0.0, vmax=vmax,
                                  aspect="equal")
                if row == 0:
                    trained = weights > 0
                    ax.scatter(unit_picks[~trained, i], unit_picks[~trained, j], s=1.5,
                               c="0.7", alpha=0.5, linewidths=0)
                    ax.scatter(unit_picks[trained, i], unit_picks[trained, j], s=1.5,
                               c="tab:cyan", alpha=0.5, linewidths=0)
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1)
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(label, fontsize=10)
            if col == 0:
                axis = "risk / max r0" if strip else names[j]
                ax.set_ylabel(("r0 + picks" if row == 0 else "final risk") + f"\n{axis}",
                              fontsize=9)
            if row == 1:
                ax.set_xlabel(names[i], fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.8, label="true risk")
    detail = ", ".join(p for p in (f"{budget} updates" if budget else "",
                                   f"B = {batch_size}" if batch_size else "", "seed 0") if p)
    fig.suptitle(f"{family.name} ({detail})\n{family.description}", fontsize=10)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
