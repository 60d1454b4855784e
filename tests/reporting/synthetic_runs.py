"""Synthetic run directories in the result schema that benchmarks write (no training)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pdts.runs import RunDir

LOSS_META = {
    "metric": {"name": "test MSE", "higher_is_better": False, "split": "test"},
    "budget_unit": "iteration",
    "task_space": {"type": "box", "low": [0.0, 0.0], "high": [5.0, 3.0],
                   "names": ["amplitude", "phase"]},
    "axis_names": ["amplitude", "phase"],
    "ood": None, "histogram": None, "pearson": True,
}
RETURN_META = {
    "metric": {"name": "validation return", "higher_is_better": True, "split": "val"},
    "budget_unit": "env steps",
    "task_space": {"type": "box", "low": [4.0], "high": [20.0], "names": ["engine power"]},
    "axis_names": ["engine power"],
    "ood": None, "histogram": None, "pearson": False,
}


def eval_record(split: str, iteration: int, mean: float, tail: float) -> dict[str, Any]:
    return {"iteration": iteration, "kind": "eval", f"{split}_mean": mean,
            f"{split}_cvar0.5": tail - 1, f"{split}_cvar0.9": tail}


def write_run(root: Path, bench: str, label: str, seed: int, *, meta: dict | None,
              final: dict[str, Any], evals: list[dict[str, Any]] | None = None,
              train: list[dict[str, Any]] | None = None, **extra: Any) -> RunDir:
    """One finished run; `evals` default to the final record alone, `meta=None` is an old run."""
    run = RunDir(root / bench / label / f"seed{seed}")
    method = label.split("__")[0]
    run.start({"benchmark": bench, "method": method, "seed": seed, "label": label},
              resume=False)
    for record in (evals if evals is not None else [final]) + (train or []):
        run.log(record)
    result = {"benchmark": bench, "method": method, "label": label, "seed": seed,
              "preset": "default", "final": final, "selected": None, "evaluations": 100,
              "budget": final["iteration"], "timing": {"train_s": 2.0, "eval_s": 1.0}, **extra}
    if meta is not None:
        result["metadata"] = meta
    run.finish(result)
    return run


def loss_runs(root: Path) -> None:
    """Lower is better, with a task histogram and Pearson diagnostics: erm and pdts x 3 seeds.

    Final test_mean: erm 1, 2, 6 (mean 3, s.e. sqrt(7/3)); pdts 0.5, 1, 1.5 (mean 1, s.e. 0.289).
    """
    finals = {"erm": [1.0, 2.0, 6.0], "pdts": [0.5, 1.0, 1.5]}
    for label, means in finals.items():
        for seed, mean in enumerate(means):
            counts = [[[0] * 4 for _ in range(4)] for _ in range(2)]
            counts[1][seed][2 if label == "pdts" else 0] = 5
            meta = {**LOSS_META, "histogram": {"axes": [0, 1], "bins": 4,
                                               "extent": [[0.0, 5.0], [0.0, 3.0]],
                                               "counts": counts}}
            final = eval_record("test", 20, mean, 2 * mean)
            write_run(root, "toy-loss", label, seed, meta=meta, final=final,
                      evals=[eval_record("test", 0, 10.0, 20.0),
                             eval_record("test", 10, 5.0, 9.0), final],
                      train=[{"iteration": i, "kind": "train", "pearson": 0.1 * i}
                             for i in (5, 15)],
                      final_per_task=[mean / 2, mean, 1.5 * mean])


def return_runs(root: Path) -> None:
    """Higher is better, with an OOD sweep: erm and pdts x 2 seeds, evaluated every 1000 steps.

    Final val_mean: erm 100, 200 (150 ± 50), pdts 50, 70 (60 ± 10); val_cvar0.9: erm 10, 30
    (20 ± 10), pdts 40, 60 (50 ± 10). So erm is best in mean, pdts in the tail.
    """
    finals = {"erm": [(100.0, 10.0), (200.0, 30.0)], "pdts": [(50.0, 40.0), (70.0, 60.0)]}
    for label, values in finals.items():
        for seed, (mean, tail) in enumerate(values):
            meta = {**RETURN_META, "ood": {"name": "engine power", "values": [2.0, 8.0, 30.0],
                                           "training_range": [4.0, 20.0],
                                           "per_value": [mean - 10, mean, mean - 20]}}
            final = eval_record("val", 2003 + seed, mean, tail)
            write_run(root, "toy-return", label, seed, meta=meta, final=final,
                      evals=[eval_record("val", 1001 + seed, mean / 2, tail / 2), final],
                      final_per_task=[tail, mean, 2 * mean - tail])


def sweep_runs(root: Path) -> None:
    """A `--sweep gamma=...` grid: final test_mean = 1 + gamma + seed."""
    for gamma in (0.5, 2, 10):
        for seed in (0, 1):
            final = eval_record("test", 10, 1.0 + gamma + seed, 3.0)
            write_run(root, "toy-loss", f"pdts__gamma={gamma}", seed, meta=LOSS_META,
                      final=final, final_per_task=[1.0, 2.0])


def old_runs(root: Path) -> None:
    """Written before results carried metadata (top-level direction, old per-task key)."""
    for seed in (0, 1):
        final = eval_record("test", 10, 1.0 + seed, 2.0)
        write_run(root, "old-bench", "erm", seed, meta=None, final=final,
                  final_test_per_task=[1.0, 2.0, 3.0],
                  selected_task_histogram=[[[0, 1], [2, 3]]],
                  timing={"train_s": 2.0, "eval_s": 1.0, "train_ms_per_iteration": 200.0})
