"""Trace one landscape run: does the sampler find the family's hardest tasks, and what does its
risk model believe meanwhile?

Prints, at updates 1, 2, 4, 8, ... and at the end: the evaluations so far, how many of them
had a base (untrained) risk in the top `--quantile` of the family's held-out base risks (a
uniform sampler expects that fraction of them), the model's kernel hyperparameters when it has
any (`lengthscale`, `outputscale`, `noise` on the standardised scale), the Pearson correlation of
the posterior mean with the current held-out risk, and the batch's mean true risk over the
held-out mean (the `picked` ratio of `benchmarks/landscapes.py`, for this batch alone).

    python benchmarks/landscape_trace.py cliff --batch-size 8 --seed 0 --budget 50
    python benchmarks/landscape_trace.py cliff --method pdts --settings '{"warmup_updates": 8}'
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from pdts.landscapes.families import get_family
from pdts.landscapes.harness import LandscapeRun, build_sampler


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("family")
    parser.add_argument("--method", default="pdts")
    parser.add_argument("--settings", default="{}", help="JSON settings for make_sampler")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", type=int, default=50)
    parser.add_argument("--quantile", type=float, default=0.05,
                        help="the top fraction of held-out base risks counted as hardest")
    args = parser.parse_args()
    if not 0 < args.quantile < 1:
        parser.error(f"--quantile must be in (0, 1); got {args.quantile}")

    family = get_family(args.family)
    sampler = build_sampler(family, args.method, args.batch_size, args.seed,
                            json.loads(args.settings))
    run = LandscapeRun(family, sampler, seed=args.seed)
    threshold = np.quantile(run.learner.heldout_base, 1 - args.quantile)
    marks = {2**k for k in range(args.budget.bit_length())} | {args.budget}
    evaluated = hard = 0
    print(f"# {args.family}, {args.method} {args.settings}, B = {args.batch_size}, seed "
          f"{args.seed}; hardest = base risk >= {threshold:.3g} (held-out top "
          f"{args.quantile:.0%}): a uniform sampler expects {args.quantile:.0%} of evaluations")
    print("| update | evaluations | in the hardest | lengthscale | outputscale | noise | PCC | "
          "picked |")
    print("|---:|---:|---:|---|---:|---:|---:|---:|")
    for update in range(1, args.budget + 1):
        heldout_mean = float(run.learner.heldout_risk().mean())
        tasks, true, _ = run.step()
        evaluated += len(tasks)
        hard += int((family.base_risk(tasks) >= threshold).sum())
        if update not in marks:
            continue
        hyper = getattr(getattr(sampler, "model", None), "hyper", None)
        kernel = (["-"] * 3 if hyper is None else
                  [str(np.round(hyper.lengthscale, 3).tolist()), f"{hyper.outputscale:.3f}",
                   f"{hyper.noise:.3f}"])
        pcc = run.measure_pcc()
        print(f"| {update} | {evaluated} | {hard} | {' | '.join(kernel)} | "
              f"{'-' if pcc is None else f'{pcc:.2f}'} | {true.mean() / heldout_mean:.2f} |")


if __name__ == "__main__":
    main()
