"""Risk models compared offline on the (task, risk) sequences that DR runs recorded.

Every DR run logs each completed sampler batch (tasks, episode returns) in its train records.
This feeds a run's sequence, in order, to fresh samplers (`--variant LABEL=METHOD[:JSON]`,
default: PDTS under the benchmark's `paper-methods` and `default` presets) through
`sampler.update`, and prints, per run and variant, the Pearson correlation of each batch's
predicted and realised risk before the model trains on it (the diagnostic the runs log), as the
mean over all batches and over the second half, and the time per update. `--rebatch N` cuts the
sequence into batches of N tasks first: what a smaller sampler batch would have given the model
to learn from (the tasks themselves would have differed; this measures prediction only).

    python benchmarks/risk_replay.py runs/dr-lunar-landable-n1                 # seconds
    python benchmarks/risk_replay.py runs/dr-lunar-landable-n1 --rebatch 10 \\
        --variant 'gp=pdts:{"risk_model": "gp"}'
    python benchmarks/risk_replay.py runs/dr-lunar-landable-n1 --unfinished   # runs in progress too
    python benchmarks/risk_replay.py runs/dr-lunar-landable-n1 --drift 4      # no replay

`--drift N` replays nothing: it cuts each sequence into N consecutive parts and prints, per
part, the correlation of the first task coordinate with the risk and the mean risk per third of
that coordinate's range, to show whether the hard tasks stay hard as the learner improves.

Replaying ERM's uniform sequence measures how well a model predicts risk on tasks it did not
choose; a model-based run's sequence is shaped by its own picks.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from pdts.benchmarks.registry import get_benchmark
from pdts.errors import InputDataError
from pdts.runs import RunDir, finished_runs, unfinished_runs
from pdts.samplers import make_sampler, parse_variant


def recorded_runs(tree: str, unfinished: bool) -> list[tuple[Path, dict[str, Any], list[Any]]]:
    """(run directory, config, metrics records) of the runs below `tree`."""
    paths = finished_runs(tree) + (unfinished_runs(tree) if unfinished else [])
    return [(path, RunDir(path).read_config(), RunDir(path).read_metrics())
            for path in sorted(paths)]


def run_space(config: dict[str, Any]) -> tuple[Any, Any]:
    """(benchmark, task space) of a stored run's config."""
    bench = get_benchmark(config["benchmark"])
    return bench, bench.task_space(bench.config_class.from_dict(config))


def sequence(metrics: list[dict[str, Any]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """A run's completed batches in order, as (tasks, risks = -returns)."""
    batches = [b for r in metrics if r.get("kind") == "train" for b in r.get("batches", [])]
    return [(np.asarray(b["tasks"], dtype=float), -np.asarray(b["returns"], dtype=float))
            for b in sorted(batches, key=lambda b: b["batch"])]


def rebatch(seq: list[tuple[np.ndarray, np.ndarray]], size: int
            ) -> list[tuple[np.ndarray, np.ndarray]]:
    """The same tasks in the same order, cut into batches of `size` (a shorter last one)."""
    if not seq:
        return []
    tasks = np.concatenate([t for t, _ in seq])
    risks = np.concatenate([r for _, r in seq])
    return [(tasks[i:i + size], risks[i:i + size]) for i in range(0, len(risks), size)]


def drift(seq: list[tuple[np.ndarray, np.ndarray]], parts: int, low: float, high: float
          ) -> list[dict[str, Any]]:
    """Per consecutive part of the sequence: its size, Pearson(first task coordinate, risk),
    and the mean risk per third of [low, high] on that coordinate (nan for an empty third)."""
    tasks = np.concatenate([t for t, _ in seq])[:, 0]
    risks = np.concatenate([r for _, r in seq])
    n, out = len(risks), []
    for k in range(parts):
        part = slice(k * n // parts, (k + 1) * n // parts)
        t, r = tasks[part], risks[part]
        third = np.clip(((t - low) / (high - low) * 3).astype(int), 0, 2)
        pearson = (float(np.corrcoef(t, r)[0, 1]) if len(r) > 1 and np.std(t) > 0
                   and np.std(r) > 0 else float("nan"))
        out.append({"n": len(r), "pearson": pearson,
                    "thirds": [float(r[third == j].mean()) if np.any(third == j) else float("nan")
                               for j in range(3)]})
    return out


def replay(method: str, settings: dict[str, Any], space: Any,
           seq: list[tuple[np.ndarray, np.ndarray]], seed: int = 0) -> dict[str, float]:
    """Feed `seq` to a fresh sampler; the Pearson values it logged and the time per update."""
    sampler = make_sampler(method, space, batch_size=max(len(r) for _, r in seq), seed=seed,
                           **settings)
    values, start = [], time.perf_counter()
    for tasks, risks in seq:
        sampler.stats.pop("pearson", None)
        sampler.update(tasks, risks)
        value = sampler.stats.get("pearson")
        if value is not None and np.isfinite(value):
            values.append(float(value))
    elapsed = time.perf_counter() - start
    half = values[len(values) // 2:]
    return {"updates": len(seq), "scored": len(values),
            "pearson": float(np.mean(values)) if values else float("nan"),
            "pearson_late": float(np.mean(half)) if half else float("nan"),
            "ms_per_update": 1e3 * elapsed / len(seq)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("tree", help="directory of DR runs (finished ones are read)")
    parser.add_argument("--variant", action="append", default=[],
                        help="LABEL=METHOD[:JSON] sampler settings (repeatable)")
    parser.add_argument("--rebatch", type=int, default=None, metavar="N",
                        help="cut each sequence into batches of N tasks")
    parser.add_argument("--seed", type=int, default=0, help="seeds every replayed sampler")
    parser.add_argument("--drift", type=int, default=None, metavar="N",
                        help="instead of replaying: risk against the first task coordinate in "
                             "each of N consecutive parts of the sequence")
    parser.add_argument("--unfinished", action="store_true",
                        help="also replay runs still in progress (what they logged so far)")
    args = parser.parse_args(argv)
    if args.drift is not None and args.drift < 1:
        print(f"--drift must be >= 1; got {args.drift}", file=sys.stderr)
        return 2
    if args.rebatch is not None and args.rebatch < 2:
        print(f"--rebatch must be >= 2 (a correlation needs two tasks); got {args.rebatch}",
              file=sys.stderr)
        return 2
    try:
        variants = [parse_variant(v) for v in args.variant]
    except InputDataError as exc:
        raise SystemExit(f"risk_replay: error: --variant: {exc}") from exc
    runs = [(path, config, sequence(metrics))
            for path, config, metrics in recorded_runs(args.tree, args.unfinished)]
    runs = [(path, config, seq) for path, config, seq in runs if seq]
    if not runs:
        print(f"no run under {args.tree} logged its sampler batches (DR runs do since "
              "2026-12-21; --unfinished includes runs in progress)", file=sys.stderr)
        return 2
    if args.drift is not None:
        print_drift(runs, args.drift, args.tree)
        return 0
    print("| run | variant | updates | tasks per update | Pearson, mean | Pearson, 2nd half | "
          "ms per update |")
    print("|---|---|---|---|---|---|---|")
    for path, config, seq in runs:
        bench, space = run_space(config)
        chosen = variants or [
            (f"pdts {preset}", "pdts", bench.resolve("pdts", 0, preset=preset)["sampler"])
            for preset in ("paper-methods", "default")]
        if args.rebatch:
            seq = rebatch(seq, args.rebatch)
        size = f"{np.mean([len(r) for _, r in seq]):.0f}"
        name = path.relative_to(args.tree)
        for label, method, settings in chosen:
            out = replay(method, settings, space, seq, args.seed)
            print(f"| {name} | {label} | {out['updates']} | {size} | {out['pearson']:.2f} | "
                  f"{out['pearson_late']:.2f} | {out['ms_per_update']:.1f} |")
    return 0


def print_drift(runs: list[tuple[Path, dict[str, Any], list[Any]]], parts: int, tree: str
                ) -> None:
    print("| run | part | tasks | Pearson(task, risk) | mean risk per third of the range "
          "(low to high) |")
    print("|---|---|---|---|---|")
    for path, config, seq in runs:
        space = run_space(config)[1]
        low, high = float(np.asarray(space.low)[0]), float(np.asarray(space.high)[0])
        for k, row in enumerate(drift(seq, parts, low, high)):
            thirds = " / ".join(f"{v:.0f}" for v in row["thirds"])
            print(f"| {path.relative_to(tree)} | {k + 1} of {parts} | {row['n']} | "
                  f"{row['pearson']:+.2f} | {thirds} |")


if __name__ == "__main__":
    sys.exit(main())
