"""Speed of the core on this machine: subset selection, risk-learner update and scoring.

Run: python benchmarks/core_speed.py   (prints a markdown table; one torch thread)
Targets (issue 2): selection B=16 of N=512 (d=2) < 1 ms; B=100 of N=6400 (d=8) < 50 ms;
B=32 of N=10^6 (d=8) < 1 s.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import pdts
from pdts.acquisition import PosteriorSampling, UpperConfidenceBound
from pdts.risk_learner import RiskLearner, RiskLearnerConfig
from pdts.testing import reference_select_diverse


def best_of(fn, repeats: int) -> float:
    """Minimum wall time of `repeats` calls, in seconds (the least-disturbed run)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    reps = 3 if args.quick else 20
    rows = []
    for k, n, d, target, objective in [(16, 512, 2, 1e-3, "sum"), (100, 6400, 8, 50e-3, "min"),
                                       (32, 10**6, 8, 1.0, "sum")]:
        points, scores = rng.random((n, d)), rng.normal(size=n)
        t = best_of(lambda: pdts.select_diverse(points, scores, k, 1.0, objective=objective),
                    reps if n < 10**6 else 3)
        note = ""
        if n == 512:
            t_loop = best_of(lambda: reference_select_diverse(points, scores, k, 1.0), 3)
            note = f"loop reference {t_loop * 1e3:.1f} ms, speed-up x{t_loop / t:.0f}"
        rows.append((f"select_diverse ({objective}) B={k} of N={n}, d={d}", t, target, note))

    for n, d in [(512, 2), (10**6, 8)]:
        for name, cfg in [("sinusoid", RiskLearnerConfig()), ("DR", RiskLearnerConfig.dr())]:
            model = RiskLearner(d, cfg, torch.Generator().manual_seed(0))
            gen = torch.Generator().manual_seed(0)
            x, y = rng.random((100, d)), rng.random(100)
            t = best_of(lambda: model.fit(x, y, gen), reps)
            rows.append((f"risk-learner update, batch 100, d={d} ({name}: "
                         f"{cfg.steps_per_update} step(s), {cfg.z_samples} z)", t, None, ""))
        pool = rng.random((n, d))
        model = RiskLearner(d, RiskLearnerConfig(), torch.Generator().manual_seed(0))
        for acq, label in [(PosteriorSampling(), "posterior sampling (1 z)"),
                           (UpperConfidenceBound(1.0, 5.0, 50), "UCB (50 z)")]:
            t = best_of(lambda: acq(model, pool, gen), reps if n < 10**6 else 2)
            rows.append((f"scoring N={n}, d={d}: {label}", t, None, ""))

    print("| operation | time | target | note |\n|---|---|---|---|")
    for label, t, target, note in rows:
        verdict = "" if target is None else f"< {target * 1e3:g} ms " + (
            "(met)" if t < target else "(MISSED)")
        print(f"| {label} | {t * 1e3:.3f} ms | {verdict} | {note} |")


if __name__ == "__main__":
    main()
