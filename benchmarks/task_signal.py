"""How much of a DR run's per-task validation return the task itself predicts.

A risk model can only steer a sampler toward hard tasks if a task's identifiers predict its
risk. This reads every finished DR run below a tree, rebuilds its fixed held-out tasks from the
run's config, and predicts each task's final mean return from the others' with two
leave-one-out predictors in unit-cube task coordinates: the mean of the `--k` nearest tasks
(any shape, but weak in many dimensions) and a linear fit (one trend per axis). It prints per
run each one's Pearson correlation and R^2 (the share of the across-task variance the task
explains; the rest is the episodes' own randomness: start states, wind, the policy's chaotic
rollouts),
the mean return per fifth of the first task axis, and where the worst tenth of the tasks lie.

    python benchmarks/task_signal.py docs/results/runs/dr-lunar-landable-n1   # seconds

Only the final evaluation keeps per-task values (`final_per_task` in `result.json`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from pdts.benchmarks.dr import validation_tasks
from pdts.benchmarks.registry import get_benchmark
from pdts.reporting import load_runs


def loo_knn(u: np.ndarray, y: np.ndarray, k: int) -> np.ndarray:
    """Leave-one-out k-NN means of `y` at the points `u` (`n x d`)."""
    d2 = ((u[:, None, :] - u[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    nearest = np.argsort(d2, axis=1, kind="stable")[:, :k]
    return y[nearest].mean(1)


def loo_linear(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Leave-one-out least-squares predictions of `y` from `[1, u]`, via the hat matrix's
    diagonal (`y_i - r_i / (1 - h_ii)`, exact for least squares)."""
    x = np.column_stack([np.ones(len(u)), u])
    hat = x @ np.linalg.pinv(x)
    resid = y - hat @ y
    return y - resid / (1.0 - np.diag(hat))


def _fit(y: np.ndarray, pred: np.ndarray) -> str:
    pearson = float(np.corrcoef(pred, y)[0, 1])
    r2 = 1.0 - float(np.mean((y - pred) ** 2) / np.var(y))
    return f"{pearson:.2f} | {r2:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("tree", help="directory of finished DR runs")
    parser.add_argument("--k", type=int, default=10, help="neighbours per prediction")
    args = parser.parse_args(argv)
    runs = [r for r in load_runs(args.tree) if r.result.get("final_per_task")]
    if not runs:
        print(f"no finished run with per-task finals under {args.tree}", file=sys.stderr)
        return 2
    if not 1 <= args.k < min(len(r.result["final_per_task"]) for r in runs):
        print(f"--k must be >= 1 and below the number of tasks; got {args.k}", file=sys.stderr)
        return 2
    print(f"| run | budget | tasks | k-NN Pearson | k-NN R^2 | linear Pearson | linear R^2 | "
          f"mean return per fifth of axis 0 (low to high) | worst tenth: mean task (all) |")
    print("|---" * 9 + "|")
    for run in runs:
        bench = get_benchmark(run.result["benchmark"])
        cfg = bench.config_class.from_dict(run.config)
        space = bench.task_space(cfg)
        tasks = np.asarray(validation_tasks(cfg, space), dtype=float)
        y = np.asarray(run.result["final_per_task"], dtype=float)
        low, high = np.asarray(space.low, float), np.asarray(space.high, float)
        u = (tasks - low) / np.where(high > low, high - low, 1.0)
        fifths = np.minimum((u[:, 0] * 5).astype(int), 4)
        per_fifth = " / ".join(f"{y[fifths == b].mean():.0f}" if np.any(fifths == b) else "-"
                               for b in range(5))
        worst = np.argsort(y, kind="stable")[:max(1, len(y) // 10)]
        where = ", ".join(f"{v:.2f}" for v in tasks[worst].mean(0))
        overall = ", ".join(f"{v:.2f}" for v in tasks.mean(0))
        name = Path(run.path).relative_to(args.tree)
        print(f"| {name} | {run.result.get('budget')} | {len(y)} | "
              f"{_fit(y, loo_knn(u, y, args.k))} | {_fit(y, loo_linear(u, y))} | "
              f"{per_fifth} | {where} ({overall}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
