"""`pdts report DIR`: aggregate finished runs into a markdown table and PNG plots.

Runs are grouped by (benchmark, label); each cell is the mean +- standard error over seeds
(s.e. = sample std / sqrt(n); blank when n = 1). Metrics come from each run's `result.json`
(final evaluation, and the checkpoint chosen by model selection when the benchmark has one) and
curves from `metrics.jsonl`.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdts.errors import InputDataError
from pdts.metrics import cvar
from pdts.runs import RunDir, atomic_write_bytes

COLUMNS = ("test_mean", "test_cvar0.5", "test_cvar0.7", "test_cvar0.9")


@dataclass
class Run:
    path: Path
    config: dict[str, Any]
    result: dict[str, Any]
    metrics: list[dict[str, Any]]

    @property
    def benchmark(self) -> str:
        return self.result.get("benchmark", self.config.get("benchmark", "?"))

    @property
    def label(self) -> str:
        return self.result.get("label") or self.config.get("label") or self.config["method"]

    @property
    def higher_is_better(self) -> bool:
        return bool(self.result.get("higher_is_better", False))


def load_runs(root: str | Path) -> list[Run]:
    """Every finished run directory below `root` (unfinished ones are listed by `pending`)."""
    root = Path(root)
    if not root.is_dir():
        raise InputDataError(f"`dir` must be an existing directory of runs; got {root}")
    runs = []
    for result_path in sorted(root.rglob("result.json")):
        run_dir = RunDir(result_path.parent)
        runs.append(Run(run_dir.path, run_dir.read_config(), run_dir.read_result(),
                        run_dir.read_metrics()))
    return runs


def pending(root: str | Path) -> list[Path]:
    return sorted(p.parent for p in Path(root).rglob("config.json")
                  if not (p.parent / "result.json").exists())


def mean_se(values: list[float]) -> tuple[float, float]:
    array = np.asarray(values, dtype=float)
    se = float(array.std(ddof=1) / math.sqrt(array.size)) if array.size > 1 else float("nan")
    return float(array.mean()), se


def _fmt(mean: float, se: float) -> str:
    return f"{mean:.3f}" if math.isnan(se) else f"{mean:.3f} ± {se:.3f}"


def _label_key(label: str) -> tuple:
    """Natural order: `pdts__gamma=2` before `pdts__gamma=10`."""
    parts = []
    for part in label.split("__"):
        key, _, value = part.partition("=")
        try:
            parts.append((key, 0, float(value), ""))
        except ValueError:
            parts.append((key, 1, 0.0, value))
    return tuple(parts)


def _groups(runs: list[Run]) -> dict[str, dict[str, list[Run]]]:
    grouped: dict[str, dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for run in sorted(runs, key=lambda r: _label_key(r.label)):
        grouped[run.benchmark][run.label].append(run)
    return grouped


def _sweeps(by_label: dict[str, list[Run]]) -> dict[str, dict[str, list[tuple[float, str]]]]:
    """Labels of the form `method__key=number`, grouped as {key: {method: [(value, label)]}}."""
    sweeps: dict[str, dict[str, list[tuple[float, str]]]] = defaultdict(lambda: defaultdict(list))
    for label in by_label:
        parts = label.split("__")
        if len(parts) != 2 or "=" not in parts[1]:
            continue
        key, _, value = parts[1].partition("=")
        try:
            sweeps[key][parts[0]].append((float(value), label))
        except ValueError:
            continue
    return sweeps


def markdown(runs: list[Run], root: Path) -> str:
    lines = [f"# Report: {root}", ""]
    for bench, by_label in _groups(runs).items():
        higher = next(iter(by_label.values()))[0].higher_is_better
        unit = "return, higher is better" if higher else "loss, lower is better"
        for source, title in (("final", "final evaluation"), ("selected", "selected checkpoint")):
            if not any(r.result.get(source) for rs in by_label.values() for r in rs):
                continue
            steps = any("env_steps_total" in r.result for rs in by_label.values() for r in rs)
            extra = " env steps (all / trained) |" if steps else ""
            lines += [f"## {bench}: {title} ({unit})", "",
                      "| method | seeds | " + " | ".join(c.replace("test_", "") for c in COLUMNS)
                      + " | evaluations |" + extra,
                      "|---" * (len(COLUMNS) + 3 + steps) + "|"]
            cells: dict[str, list[tuple[float, float]]] = {}
            for label, rs in by_label.items():
                records = [_metrics_of(r, source) for r in rs]
                cells[label] = [mean_se([m[c] for m in records]) for c in COLUMNS]
            best = {}
            for i in range(len(COLUMNS)):
                pick = max if higher else min
                best[i] = pick(cells, key=lambda lab: cells[lab][i][0])
            for label, rs in by_label.items():
                row = [f"**{_fmt(*cells[label][i])}**" if best[i] == label else
                       _fmt(*cells[label][i]) for i in range(len(COLUMNS))]
                evals = np.mean([r.result.get("evaluations", float("nan")) for r in rs])
                line = f"| {label} | {len(rs)} | " + " | ".join(row) + f" | {evals:.0f} |"
                if steps:
                    total = np.mean([r.result.get("env_steps_total", np.nan) for r in rs])
                    trained = np.mean([r.result.get("env_steps_trained", np.nan) for r in rs])
                    line += f" {total:.0f} / {trained:.0f} |"
                lines.append(line)
            lines.append("")
        lines += _timing_table(by_label)
    waiting = pending(root)
    if waiting:
        lines += [f"{len(waiting)} run(s) not finished (not in the table): "
                  + ", ".join(str(p.relative_to(root)) for p in waiting[:10]), ""]
    return "\n".join(lines)


def _timing_table(by_label: dict[str, list[Run]]) -> list[str]:
    """Mean per-run compute split (benchmarks that record `timing` with `*_s` entries)."""
    keys = sorted({k[:-2] for rs in by_label.values() for r in rs
                   for k in r.result.get("timing", {})
                   if k.endswith("_s") and not k.endswith("per_s")})  # rates are not times
    if not keys:
        return []
    lines = ["Compute per run (mean over seeds; seconds, and ms per iteration where recorded):", "",
             "| method | " + " | ".join(keys) + " | total |", "|---" * (len(keys) + 2) + "|"]
    for label, rs in by_label.items():
        cells, total = [], 0.0
        for key in keys:
            sec = float(np.mean([r.result.get("timing", {}).get(f"{key}_s", np.nan) for r in rs]))
            per = [r.result.get("timing", {}).get(f"{key}_ms_per_iteration") for r in rs]
            total += sec
            cells.append(f"{sec:.1f} s" + (f" ({np.mean(per):.2f} ms/it)" if None not in per
                                            else ""))
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {total:.1f} s |")
    return lines + [""]


def _metrics_of(run: Run, source: str) -> dict[str, float]:
    record = run.result.get(source) or {}
    return record.get("metrics", record) if source == "selected" else record


def _curves(runs: list[Run], key: str, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and s.e. over runs of the k-th logged `key`, at the runs' mean k-th iteration.

    Runs are aligned by record order, not exact iteration: RL evaluations fire at the first
    step past each schedule point, which differs slightly between runs (DRM's kept episodes
    arrive in bursts).
    """
    series = [[(r["iteration"], r[key]) for r in run.metrics
               if r.get("kind") == kind and key in r] for run in runs]
    if len({tuple(i for i, _ in s) for s in series}) > 1 and kind == "train":
        return _binned([s for s in series if s])
    n = min((len(s) for s in series), default=0)
    if n == 0:
        return np.array([]), np.array([]), np.array([])
    x = np.array([[s[i][0] for i in range(n)] for s in series], dtype=float).mean(0)
    values = np.array([[s[i][1] for i in range(n)] for s in series], dtype=float)
    if len(series) > 1:
        se = values.std(0, ddof=1) / math.sqrt(len(series))
    else:
        se = np.zeros(n)
    return x, values.mean(0), se


def _binned(series: list[list[tuple[int, float]]], bins: int = 20
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs that log at different steps (RL diagnostics): per-run means in common bins, then
    mean and s.e. over the runs that logged in each bin; empty bins are left out."""
    top = max((s[-1][0] for s in series if s), default=0)
    edges = np.linspace(0, top, bins + 1)
    table = np.full((len(series), bins), np.nan)
    for row, s in zip(table, series):
        it = np.array([i for i, _ in s], dtype=float)
        val = np.array([v for _, v in s], dtype=float)
        which = np.clip(np.searchsorted(edges, it, side="right") - 1, 0, bins - 1)
        for b in np.unique(which):
            row[b] = val[which == b].mean()
    count = np.sum(~np.isnan(table), axis=0)
    keep = count > 0
    mean = np.nanmean(table[:, keep], axis=0)
    se = np.zeros(keep.sum())
    for j, column in enumerate(table[:, keep].T):  # s.e. only where >= 2 runs logged
        values = column[~np.isnan(column)]
        if values.size > 1:
            se[j] = values.std(ddof=1) / math.sqrt(values.size)
    return 0.5 * (edges[:-1] + edges[1:])[keep], mean, se


def plot(runs: list[Run], out: Path) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths: dict[str, str] = {}
    for bench, by_label in _groups(runs).items():
        higher = next(iter(by_label.values()))[0].higher_is_better
        slug = bench.replace("/", "_")
        xlabel = "environment steps" if higher else "iteration"

        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for ax, key, title in zip(axes, ("test_mean", "test_cvar0.9"), ("average", "CVaR$_{0.9}$")):
            for label, rs in by_label.items():
                x, m, se = _curves(rs, key, "eval")
                if x.size:
                    ax.plot(x, m, label=label)
                    ax.fill_between(x, m - se, m + se, alpha=0.2)
            ax.set(title=f"{bench}: test {title}", xlabel=xlabel,
                   ylabel="return" if higher else "MSE")
            if not higher:
                ax.set_yscale("log")
        axes[1].legend(fontsize=7)
        paths[f"{slug}_curves"] = _save(fig, out / f"{slug}_curves.png")

        fig, ax = plt.subplots(figsize=(5.5, 4))
        alphas = np.linspace(0.05, 0.95, 19)
        for label, rs in by_label.items():
            per_task = [r.result["final_test_per_task"] for r in rs
                        if "final_test_per_task" in r.result]
            if per_task:
                curve = [np.mean([cvar(v, a, returns=higher) for v in per_task]) for a in alphas]
                ax.plot(alphas, curve, marker=".", label=label)
        ax.set(title=f"{bench}: CVaR$_\\alpha$ of the final test set", xlabel="alpha",
               ylabel="return" if higher else "MSE")
        ax.legend(fontsize=7)
        paths[f"{slug}_cvar_alpha"] = _save(fig, out / f"{slug}_cvar_alpha.png")

        hist_labels = [lab for lab, rs in by_label.items()
                       if "selected_task_histogram" in rs[0].result and
                       rs[0].config["method"] in ("mpts", "pdts", "mpts+p", "mpts+d", "erm")]
        if hist_labels:
            ncols = min(6, len(hist_labels))
            nrows = math.ceil(len(hist_labels) / ncols)
            fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 3.2 * nrows),
                                     squeeze=False)
            for ax in axes.flat[len(hist_labels):]:
                ax.axis("off")
            for ax, label in zip(axes.flat, hist_labels):
                counts = sum(np.asarray(r.result["selected_task_histogram"])[-1]
                             for r in by_label[label])
                freq = counts / counts.sum()
                ax.imshow(freq.T, origin="lower", extent=(0.1, 5.0, 0.0, math.pi), aspect="auto",
                          cmap="viridis")
                ax.set(title=f"{label}\n(2nd half of training)", xlabel="amplitude a",
                       ylabel="phase b")
            paths[f"{slug}_task_histogram"] = _save(fig, out / f"{slug}_task_histogram.png")

        fig, ax = plt.subplots(figsize=(5.5, 4))
        drawn = False
        for label, rs in by_label.items():
            x, m, se = _curves(rs, "pearson", "train")
            if x.size:
                ax.plot(x, m, label=label)
                ax.fill_between(x, m - se, m + se, alpha=0.2)
                drawn = True
        if drawn:
            ax.set(title=f"{bench}: risk-learner Pearson correlation", xlabel=xlabel,
                   ylabel="PCC(predicted, realised risk)")
            ax.axhline(0, color="grey", lw=0.5)
            ax.legend(fontsize=7)
            paths[f"{slug}_pearson"] = _save(fig, out / f"{slug}_pearson.png")
        else:
            plt.close(fig)

        for key, methods in _sweeps(by_label).items():
            fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
            for ax, metric, title in zip(axes, ("test_mean", "test_cvar0.9"),
                                         ("average", "CVaR$_{0.9}$")):
                for method, points in methods.items():
                    points = sorted(points)
                    stats = [mean_se([_metrics_of(r, "final")[metric] for r in by_label[lab]])
                             for _, lab in points]
                    xs = [v for v, _ in points]
                    ax.errorbar(xs, [m for m, _ in stats],
                                yerr=[0 if math.isnan(e) else e for _, e in stats],
                                marker="o", capsize=3, label=method)
                    if min(xs) > 0 and max(xs) / min(xs) > 10:
                        ax.set_xscale("log", base=2)
                ax.set(title=f"{bench}: final test {title}", xlabel=key,
                       ylabel="return" if higher else "MSE")
                ax.legend(fontsize=7)
            paths[f"{slug}_sweep_{key}"] = _save(fig, out / f"{slug}_sweep_{key}.png")

        ood = [(label, rs) for label, rs in by_label.items() if rs[0].result.get("ood")]
        if ood:
            fig, ax = plt.subplots(figsize=(6, 4))
            for label, rs in ood:
                xs = rs[0].result["ood"]["main_engine_power"]
                ys = np.mean([r.result["ood"]["mean_return"] for r in rs], axis=0)
                ax.plot(xs, ys, marker=".", label=label)
            ax.axvspan(4, 20, color="grey", alpha=0.1, label="training range")
            ax.set(title=f"{bench}: out-of-distribution returns", xlabel="main engine power",
                   ylabel="mean return")
            ax.legend(fontsize=7)
            paths[f"{slug}_ood"] = _save(fig, out / f"{slug}_ood.png")
    return paths


def _save(fig, path: Path) -> str:
    import io

    import matplotlib.pyplot as plt

    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
    return str(path)


def write_report(root: str | Path, *, out: str | Path | None = None,
                 plots: bool = True) -> dict[str, str]:
    """Write `report.md` (and plots) for the runs below `root`; returns the written paths."""
    root = Path(root)
    runs = load_runs(root)
    if not runs:
        raise InputDataError(
            f"`dir` must contain finished runs (result.json); found none in {root}"
        )
    out = Path(out) if out is not None else root
    paths = plot(runs, out) if plots else {}
    text = markdown(runs, root)
    if paths:
        text += "\n" + "\n".join(f"![{name}]({Path(p).name})" for name, p in paths.items()) + "\n"
    report_path = out / "report.md"
    atomic_write_bytes(report_path, text.encode())
    return {"markdown": str(report_path), **paths}
