"""How concentrated each method's trained-on tasks are (the paper's Fig. 3 argument, in numbers).

Reads the 2-d task histograms that 2-d benchmarks store in each finished run's result (ReacherPos:
20 x 20 bins over the goal square, one histogram per half of training) and prints, per method,
averaged over seeds, for the second half of training:

- `entropy`: the histogram's entropy over log(bins), 1 for uniform coverage, 0 for one bin;
- `top10`: the share of trained tasks in the 10 % most-visited bins (0.1 for uniform);
- `empty`: the fraction of bins never trained on.

    python benchmarks/task_concentration.py runs/metarl-reacherpos [runs/other ...]
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np


def concentration(counts: np.ndarray) -> dict[str, float]:
    """`counts (bins, bins)` -> entropy / log(bins), top-10 % share, empty-bin fraction."""
    p = counts.ravel() / counts.sum()
    nz = p[p > 0]
    top = np.sort(p)[::-1][: max(1, math.ceil(0.1 * p.size))]
    return {"entropy": float(-(nz * np.log(nz)).sum() / math.log(p.size)),
            "top10": float(top.sum()), "empty": float((p == 0).mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("roots", type=Path, nargs="+")
    args = parser.parse_args()
    rows: dict[str, list[dict[str, float]]] = defaultdict(list)
    for root in args.roots:
        for path in sorted(root.rglob("result.json")):
            result = json.loads(path.read_text())
            hist = (result.get("metadata") or {}).get("histogram")
            if hist is None:
                continue
            counts = np.asarray(hist["counts"], dtype=float)
            last = counts[-1] if counts.ndim == 3 else counts  # second half of training
            if last.sum() > 0:
                rows[f"{root.name}/{result['label']}"].append(concentration(last))
    if not rows:
        print("no finished runs with 2-d task histograms under " + ", ".join(map(str, args.roots)))
        return
    print("| runs / method | seeds | entropy (1 = uniform) | top-10 % bins' share | empty bins |")
    print("|---|---|---|---|---|")
    for label in sorted(rows):
        stats = rows[label]
        cells = [f"{np.mean([s[k] for s in stats]):.3f}" for k in ("entropy", "top10", "empty")]
        print(f"| {label} | {len(stats)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
