"""PNG figures of one benchmark's runs, labelled from the runs' metadata.

Learning curves, CVaR against alpha, where the trained-on tasks fell (a 2-d histogram with a
colour bar), the out-of-distribution sweep, metric against sweep value for grid sweeps, and the
risk learner's Pearson correlation. A figure with nothing to draw is not written.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from pdts.errors import MissingDependencyError
from pdts.metrics import cvar
from pdts.reporting.aggregate import (
    Curve, curve, headline, mean_se, metric_columns, sweeps,
)
from pdts.reporting.load import Run, warn
from pdts.reporting.schema import Metadata, final_per_task, record
from pdts.runs import atomic_write_bytes

ALPHAS = np.linspace(0.05, 0.95, 19)


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as exc:
        raise MissingDependencyError(
            "`pdts report` needs matplotlib for plots: pip install 'pdts[bench]', or pass "
            "--no-plots") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_benchmark(bench: str, by_label: dict[str, list[Run]], out: Path) -> dict[str, str]:
    """Every figure of one benchmark; returns {name: path} of those written."""
    plt = _pyplot()
    runs = [r for rs in by_label.values() for r in rs]
    meta = runs[0].meta
    slug = bench.replace("/", "_")
    columns = metric_columns(runs)
    figures = {
        "curves": _curves(plt, bench, by_label, meta, columns),
        "cvar_alpha": _cvar_alpha(plt, bench, by_label, meta),
        "task_histogram": _histograms(plt, bench, by_label, meta),
        "pearson": _pearson(plt, bench, by_label, meta),
        "ood": _ood(plt, bench, by_label, meta),
        **{f"sweep_{key}": _sweep(plt, bench, by_label, meta, columns, key, series)
           for key, series in sweeps(list(by_label)).items()},
    }
    paths = {}
    for name, fig in figures.items():
        if fig is not None:
            paths[f"{slug}_{name}"] = _save(plt, fig, out / f"{slug}_{name}.png")
    if figures["curves"] is None:
        warn(f"{bench}: no run logged evaluations, so there are no learning curves")
    return paths


def _curves(plt: Any, bench: str, by_label: dict[str, list[Run]], meta: Metadata,
            columns: list[str]) -> Any:
    keys = headline(columns)
    curves = {(key, label): curve(rs, key) for key in keys for label, rs in by_label.items()}
    if not any(len(c) for c in curves.values()):
        return None
    fig, axes = plt.subplots(1, len(keys), figsize=(5.5 * len(keys), 4), squeeze=False,
                             layout="constrained")
    for ax, key in zip(axes[0], keys):
        positive = True
        for label in by_label:
            c = curves[key, label]
            if len(c):
                _band(ax, c, label)
                positive &= bool(np.all(c.mean - c.se > 0))
        ax.set(title=f"{bench}: {_describe(key)}", xlabel=meta.budget_unit,
               ylabel=meta.metric.name)
        if not meta.metric.higher_is_better and positive:
            ax.set_yscale("log")  # losses span decades while training
    axes[0][-1].legend(fontsize=7)
    return fig


def _band(ax: Any, c: Curve, label: str) -> None:
    ax.plot(c.x, c.mean, label=label)
    ax.fill_between(c.x, c.mean - c.se, c.mean + c.se, alpha=0.2)


def _describe(column: str) -> str:
    split, _, stat = column.partition("_")
    return f"{split} average" if stat == "mean" else f"{split} CVaR$_{{{stat[4:]}}}$"


def _cvar_alpha(plt: Any, bench: str, by_label: dict[str, list[Run]], meta: Metadata) -> Any:
    higher = meta.metric.higher_is_better
    lines = {}
    for label, rs in by_label.items():
        per_task = [v for v in (final_per_task(r.result) for r in rs) if v]
        if per_task:
            lines[label] = [np.mean([cvar(v, a, returns=higher) for v in per_task])
                            for a in ALPHAS]
    if not lines:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4), layout="constrained")
    for label, values in lines.items():
        ax.plot(ALPHAS, values, marker=".", label=label)
    ax.set(title=f"{bench}: CVaR$_\\alpha$ of the final evaluation", xlabel="alpha",
           ylabel=meta.metric.name)
    ax.legend(fontsize=7)
    return fig


def _histograms(plt: Any, bench: str, by_label: dict[str, list[Run]], meta: Metadata) -> Any:
    """Frequencies pooled over seeds, one panel per label, on one colour scale."""
    panels = {}
    for label, rs in by_label.items():
        hists = [r.meta.histogram for r in rs if r.meta.histogram is not None]
        shapes = {h.counts.shape for h in hists}
        if len(shapes) > 1:
            warn(f"{bench} / {label}: task histograms of different shapes "
                 f"{sorted(shapes)}; left out")
        elif hists:
            counts = sum(h.counts for h in hists)
            if counts.sum() > 0:
                panels[label] = (hists[0], counts / counts.sum())
    if not panels:
        return None
    ncols = min(6, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols + 0.8, 3.2 * nrows),
                             squeeze=False,
                             layout="constrained")
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    top = max(float(freq.max()) for _, freq in panels.values())
    image = None
    for ax, (label, (hist, freq)) in zip(axes.flat, panels.items()):
        i, j = hist.axes
        extent = (*hist.extent[0], *hist.extent[1]) if hist.extent else None
        image = ax.imshow(freq.T, origin="lower", extent=extent, aspect="auto", cmap="viridis",
                          vmin=0.0, vmax=top)
        phase = f"\n(last of {hist.phases} training phases)" if hist.phases > 1 else ""
        unit = "" if extent else " (bin)"
        ax.set(title=f"{label}{phase}", xlabel=meta.axis_name(i) + unit,
               ylabel=meta.axis_name(j) + unit)
    fig.colorbar(image, ax=list(axes.flat), label="fraction of trained-on tasks")
    return fig


def _pearson(plt: Any, bench: str, by_label: dict[str, list[Run]], meta: Metadata) -> Any:
    curves = {}
    for label, rs in by_label.items():
        logging = [r for r in rs if r.meta.pearson]
        if logging:
            c = curve(logging, "pearson", "train")
            if len(c):
                curves[label] = c
    if not curves:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4), layout="constrained")
    for label, c in curves.items():
        _band(ax, c, label)
    ax.set(title=f"{bench}: risk-learner Pearson correlation", xlabel=meta.budget_unit,
           ylabel="PCC(predicted, realised risk)")
    ax.axhline(0, color="grey", lw=0.5)
    ax.legend(fontsize=7)
    return fig


def _ood(plt: Any, bench: str, by_label: dict[str, list[Run]], meta: Metadata) -> Any:
    lines = {}
    for label, rs in by_label.items():
        sweeps_ = [r.meta.ood for r in rs if r.meta.ood is not None]
        if not sweeps_:
            continue
        if len({s.values for s in sweeps_}) > 1:
            warn(f"{bench} / {label}: runs swept different OOD values; left out of "
                 "the OOD plot")
            continue
        values = np.array([s.per_value for s in sweeps_])
        se = values.std(0, ddof=1) / math.sqrt(len(values)) if len(values) > 1 else None
        lines[label] = (sweeps_[0], values.mean(0), se)
    if not lines:
        return None
    fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    first = next(iter(lines.values()))[0]
    for label, (sweep, mean, se) in lines.items():
        ax.errorbar(sweep.values, mean, yerr=se, marker=".", capsize=2, label=label)
    if first.training_range:
        ax.axvspan(*first.training_range, color="grey", alpha=0.1, label="training range")
    ax.set(title=f"{bench}: out of distribution", xlabel=first.name,
           ylabel=meta.metric.name)
    ax.legend(fontsize=7)
    return fig


def _sweep(plt: Any, bench: str, by_label: dict[str, list[Run]], meta: Metadata,
           columns: list[str], key: str, series: dict[str, list[tuple[float, str]]]) -> Any:
    metrics = headline(columns)
    if not metrics:
        return None
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 3.8), squeeze=False,
                             layout="constrained")
    for ax, metric in zip(axes[0], metrics):
        for name, points in series.items():
            finals = {label: [rec[metric] for rec in (record(r.result, "final")
                                                       for r in by_label[label])
                              if rec and metric in rec] for _, label in points}
            points = [(v, label) for v, label in points if finals[label]]
            if not points:
                continue
            stats = [mean_se(finals[label]) for _, label in points]
            xs = [v for v, _ in points]
            ax.errorbar(xs, [m for m, _ in stats],
                        yerr=[0.0 if math.isnan(e) else e for _, e in stats],
                        marker="o", capsize=3, label=name)
            if min(xs) > 0 and max(xs) / min(xs) > 10:
                ax.set_xscale("log", base=2)
        ax.set(title=f"{bench}: final {_describe(metric)}", xlabel=key,
               ylabel=meta.metric.name)
        ax.legend(fontsize=7)
    return fig


def _save(plt: Any, fig: Any, path: Path) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
    return str(path)
