"""Paired comparison of runs: each method minus ERM on the same seed (Meta-RL, DR, any tree).

Every method of a seed starts from the same policy and meets the same meta-test tasks, so
per-seed differences remove the (large) spread between initialisations that the unpaired
mean ± s.e. of `pdts report` carries. Prints a markdown table of the final meta-test or, with
`--last K`, of each run's average over its last K meta-tests: MAML-TRPO's meta-test return jumps
between evaluations (a CVaR_0.9 of -17 can read -68 one evaluation and -16 the next), so one
evaluation point ranks methods by luck more than the average of a few does.

    python benchmarks/metarl_paired.py runs/metarl-reacherpos-budget [--baseline erm] [--last 3]
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path

from pdts.runs import RunDir, finished_runs

CANDIDATES = ("test_mean", "test_cvar0.5", "test_cvar0.7", "test_cvar0.9", "test_cvar0.95",
              "test_success")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path)
    parser.add_argument("--baseline", default="erm")
    parser.add_argument("--last", type=int, default=1,
                        help="average each run over its last K meta-tests (default 1: the final)")
    args = parser.parse_args()
    if args.last < 1:
        parser.error(f"--last must be >= 1; got {args.last}")
    found: list[tuple[dict, list[dict]]] = []
    for run in finished_runs(args.root):  # the run store's own discovery
        store = RunDir(run)
        result = store.read_result()
        evals = [r for r in store.read_metrics() if r.get("kind") == "eval"]
        last = evals[-args.last:]
        if len(last) < args.last:
            parser.error(f"{run} has {len(evals)} meta-tests, fewer than --last "
                         f"{args.last}")
        found.append((result, last))
    # the metrics every run logs (Meta-RL adds CVaR_0.95, DR success rates where defined)
    keys = [k for k in CANDIDATES if all(k in r for _, last in found for r in last)]
    runs: dict[str, dict[int, dict]] = defaultdict(dict)
    for result, last in found:
        runs[result["label"]][int(result["seed"])] = {
            key: sum(r[key] for r in last) / len(last) for key in keys}
    if args.baseline not in runs:
        print(f"no {args.baseline!r} runs under {args.root}: nothing to pair with")
        return
    base = runs[args.baseline]
    # two relative columns: the per-seed average (how metarl.md reads it) and the difference of
    # the paired means over the baseline's mean, which stays meaningful when the baseline's
    # CVaR is near 0 on some seed (returns that cross zero, as on ErgoReacher)
    print("| method | paired seeds | " + " | ".join(k.replace("test_", "") for k in keys)
          + " | CVaR_0.9 vs " + args.baseline + " (per seed) | CVaR_0.9 vs " + args.baseline
          + " (of the means) |")
    print("|---|---|" + "---|" * (len(keys) + 2))
    for label in sorted(runs):
        seeds = sorted(set(runs[label]) & set(base))
        if label == args.baseline or not seeds:
            continue
        cells = []
        for key in keys:
            diffs = [runs[label][s][key] - base[s][key] for s in seeds]
            mean = sum(diffs) / len(diffs)
            se = (math.sqrt(sum((d - mean) ** 2 for d in diffs) / (len(diffs) - 1))
                  / math.sqrt(len(diffs))) if len(diffs) > 1 else float("nan")
            cells.append(f"{mean:+.2f} ± {se:.2f}")
        rel = [(runs[label][s]["test_cvar0.9"] - base[s]["test_cvar0.9"])
               / abs(base[s]["test_cvar0.9"]) for s in seeds]
        wins = sum(r > 0 for r in rel)
        base_mean = sum(base[s]["test_cvar0.9"] for s in seeds) / len(seeds)
        gain = sum(runs[label][s]["test_cvar0.9"] for s in seeds) / len(seeds) - base_mean
        print(f"| {label} | {len(seeds)} | " + " | ".join(cells)
              + f" | {100 * sum(rel) / len(rel):+.1f}% (better on {wins}/{len(seeds)}) | "
              + f"{100 * gain / abs(base_mean):+.1f}% |")


if __name__ == "__main__":
    main()
