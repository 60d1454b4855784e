"""Speed of the core on this machine: selection, risk-model updates, scoring, whole runs.

Run: python benchmarks/core_speed.py [--quick] [--sinusoid-iterations N] [--pool-only]
[--sinusoid-parts] [--in-loop] [--ratio-only] [--pdts-set KEY=VALUE ...] (prints a markdown
table; one torch thread). `--ratio-only` runs just the side-by-side sinusoid row, with
`--pdts-set`s for the PDTS side; `--in-loop` what the sampler's step costs inside the
sinusoid's training loop against outside it. `--pool-only` times just the
10^6-pool rows, split into scoring and selection: run it under `PYTHONPATH=<another
checkout>/src` too, interleaved, to compare two versions of the library side by side.
`--sinusoid-parts` times the default PDTS sampler's parts on the sinusoid's task space (B = 16,
`sample()` then `update()` on synthetic risks, outside a run). Targets: selection B=16 of N=512 (d=2) < 1 ms;
B=100 of N=6400 (d=8) < 50 ms; default PDTS scoring and selecting B=32 of a 10^6 pool (d=8)
< 0.5 s (drawing the pool is timed on its own row); a default-preset sinusoid PDTS run <= 1.25x
an ERM run, both measured here side by side (interleaved, best of `--repeats`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
from threadpoolctl import threadpool_limits

import pdts
from pdts.acquisition import PosteriorSampling, UpperConfidenceBound
from pdts.risk_models import RiskLearner, RiskLearnerConfig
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
    parser.add_argument("--sinusoid-iterations", type=int, default=2000,
                        help="iterations of each side-by-side sinusoid run (0: skip)")
    parser.add_argument("--repeats", type=int, default=2, help="sinusoid runs per method")
    parser.add_argument("--pool-only", action="store_true",
                        help="only the default PDTS rows on a 10^6 pool, scoring and selection "
                             "apart")
    parser.add_argument("--ratio-only", action="store_true",
                        help="only the side-by-side sinusoid ERM / PDTS row")
    parser.add_argument("--pdts-set", action="append", default=[], metavar="KEY=VALUE",
                        help="a `--set` for the PDTS side of the sinusoid ratio (repeatable), "
                             "e.g. pool_ratio=16: what a non-default setting would cost")
    parser.add_argument("--in-loop", action="store_true",
                        help="only the PDTS sampler step's cost inside the sinusoid's training "
                             "loop against outside it (--pdts-set: sampler settings only)")
    parser.add_argument("--sinusoid-parts", action="store_true",
                        help="only the default PDTS sampler's parts on the sinusoid's space")
    args = parser.parse_args()
    for kv in args.pdts_set:
        if "=" not in kv or not kv.partition("=")[0]:
            parser.error(f"--pdts-set must be KEY=VALUE; got {kv!r}")
    torch.set_num_threads(1)
    threadpool_limits(1)  # one BLAS thread too, as every pdts run uses (see pdts.grid.execute)
    rng = np.random.default_rng(0)
    reps = 3 if args.quick else 20
    rows = []
    if args.in_loop:
        try:
            rows = sinusoid_in_loop(args.pdts_set)
        except pdts.PDTSError as exc:  # a --pdts-set the sampler does not take
            parser.error(f"--pdts-set: {exc}")
        print_rows(rows)
        return
    if args.ratio_only:
        print_rows([sinusoid_ratio(args.sinusoid_iterations, args.repeats, args.pdts_set)])
        return
    if args.pool_only or args.sinusoid_parts:
        rows += pool_rows(rng, split=True) if args.pool_only else sinusoid_parts(rng)
        print_rows(rows)
        return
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

    for name in pdts.available_risk_models():
        if name in ("neural_process", "per_item"):
            continue  # the neural process is timed above; per_item is for finite pools
        model = pdts.make_risk_model(name, 8, seed=0)
        gen = torch.Generator().manual_seed(0)
        for _ in range(40):  # past the early refits, into the steady state
            x = rng.random((16, 8))
            model.update(x, x[:, 0], gen)
        t = best_of(lambda: model.update(x, x[:, 0], gen), reps)
        rows.append((f"risk model {name}: update, batch 16, d=8 (steady state)", t, None, ""))

    rows += pool_rows(rng)
    if args.sinusoid_iterations:
        rows.append(sinusoid_ratio(args.sinusoid_iterations, args.repeats, args.pdts_set))
    print_rows(rows)


def pool_rows(rng: np.random.Generator, split: bool = False) -> list[tuple]:
    """Default PDTS on a 10^6 pool in 8-d: scoring + selection (the target), and `sample()`."""
    space = pdts.Box(np.zeros(8), np.ones(8))
    sampler = pdts.make_sampler("pdts", space, batch_size=32, pool_size=10**6, seed=0)
    for _ in range(3):
        tasks = sampler.sample()
        sampler.update(tasks, tasks[:, 0])
    pool = space.sample(10**6, rng)
    gen = torch.Generator().manual_seed(0)
    scores = sampler.acquisition(sampler.model, pool, gen)

    def score_and_select() -> None:
        sampler.selector(pool, pool, sampler.acquisition(sampler.model, pool, gen), 32)

    rows = []
    if split:
        rows.append(("default PDTS scoring: 10^6 pool, d=8",
                     best_of(lambda: sampler.acquisition(sampler.model, pool, gen), 3), None, ""))
        rows.append(("default PDTS selection: B=32 of the scored 10^6 pool",
                     best_of(lambda: sampler.selector(pool, pool, scores, 32), 3), None, ""))
    t = best_of(score_and_select, 3)
    rows.append(("default PDTS scoring + selection: B=32 of a 10^6 pool, d=8", t, 0.5,
                 f"pdts at {_code()}, risk model {type(sampler.model).__name__}, "
                 f"{sampler.selector!r}"))
    if not split:
        rows.append(("default PDTS sample(): the same plus drawing the pool",
                     best_of(sampler.sample, 3), None, ""))
    return rows


def sinusoid_parts(rng: np.random.Generator, iterations: int = 2000, warmup: int = 300
                   ) -> list[tuple]:
    """Per-iteration time of the default PDTS sampler on the sinusoid's space, part by part.

    The parts are timed by wrapping the library's functions for the duration (a profiler's own
    overhead would swamp parts of tens of microseconds); nested parts are indented."""
    from pdts.benchmarks.sinusoid import SINUSOID_SPACE
    from pdts.risk_models import _kernel, random_features
    from pdts import selection
    spent: dict[str, float] = {}
    sampler = pdts.make_sampler("pdts", SINUSOID_SPACE, batch_size=16, seed=0)
    parts = [(random_features.RandomFeatureModel, "sample", "scoring (the posterior draw)"),
             (_kernel.FourierFeatures, "evaluate", "  the pool's random features"),
             (random_features.RandomFeatureModel, "_factor", "  Cholesky and mean weights"),
             (selection, "select_diverse", "selection"),
             (selection, "_greedy_min", "  the greedy"),
             (selection, "_transform", "  the rank transform"),
             (random_features.RandomFeatureModel, "update", "model update"),
             (random_features, "fit_hyper", "  kernel refits (amortised)"),
             (random_features.RandomFeatureModel, "predict_mean", "Pearson prediction"),
             (type(SINUSOID_SPACE), "sample_pool", "drawing the pool")]

    def timed(fn, label):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - start
        return wrapper

    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in parts]
    for (owner, name, label), (_, _, fn) in zip(parts, originals):
        setattr(owner, name, timed(fn, label))
    try:
        total = 0.0
        for i in range(warmup + iterations):
            if i == warmup:
                spent.clear()
            start = time.perf_counter()
            tasks = sampler.sample()
            sampler.update(tasks, np.sin(tasks).sum(1) + 0.1 * rng.normal(size=len(tasks)))
            total += (time.perf_counter() - start) * (i >= warmup)
    finally:
        for owner, name, fn in originals:
            setattr(owner, name, fn)
    rows = [(f"sinusoid space, default PDTS sample() + update(), per iteration "
             f"({iterations} after {warmup})", total / iterations, None,
             f"pdts at {_code()}")]
    rows += [(f"per iteration: {label}", spent.get(label, 0.0) / iterations, None, "")
             for _, _, label in parts]
    return rows


def _code() -> str:
    """The library's commit (with `+dirty`), or its version outside a checkout."""
    from pdts.provenance import provenance
    info = provenance()
    commit = info.get("commit")
    return (commit[:7] + ("+dirty" if info.get("dirty") else "")) if commit else info["pdts"]


def print_rows(rows: list[tuple]) -> None:
    print("| operation | time | target | note |\n|---|---|---|---|")
    for label, t, target, note in rows:
        if isinstance(target, str):  # a ratio row
            print(f"| {label} | x{t:.3f} | {target} | {note} |")
            continue
        verdict = "" if target is None else f"< {target * 1e3:g} ms " + (
            "(met)" if t < target else "(MISSED)")
        print(f"| {label} | {t * 1e3:.3f} ms | {verdict} | {note} |")


def sinusoid_in_loop(pdts_sets: Sequence[str] = (), turns: int = 100, per_turn: int = 10
                     ) -> list[tuple]:
    """What the default PDTS sampler's step costs inside a training loop, against outside one.

    A default-preset ERM sinusoid experiment (built as `pdts run` builds it) and a default PDTS
    sampler on the sinusoid's space (synthetic risks, warmed up 300 steps), in one process, in
    three kinds of turn that rotate `turns` times (`per_turn` iterations each, so that all three
    meet the same machine state): the learner's step alone, the sampler's step then the
    learner's (as in a PDTS run), and the sampler's step alone. The sampler's code and data
    evict the learner's from the caches and the other way round, so a step costs more in the
    loop than `--sinusoid-parts` measures; the first two rows say by how much."""
    from pdts.benchmarks.base import parse_value
    from pdts.benchmarks.registry import get_benchmark
    from pdts.benchmarks.sinusoid import SINUSOID_SPACE
    bench = get_benchmark("sinusoid")
    config = bench.config_class.from_dict(bench.resolve("erm", 0, overrides={"iterations": 10**9}))
    exp = bench.experiment(config)
    settings = {k: parse_value(v) for k, _, v in (kv.partition("=") for kv in pdts_sets)}
    sampler = pdts.make_sampler("pdts", SINUSOID_SPACE, batch_size=config.batch_size, seed=0,
                                **settings)
    rng = np.random.default_rng(0)

    def sampler_step() -> None:
        tasks = sampler.sample()
        sampler.update(tasks, np.sin(tasks).sum(1) + 0.1 * rng.normal(size=len(tasks)))

    def learner_step() -> None:
        exp.train(exp.iteration + 1)

    exp.train(100)
    for _ in range(300):
        sampler_step()
    kinds = ("learner alone", "sampler then learner", "sampler alone")
    spent = {kind: [0.0, 0.0] for kind in kinds}  # (sampler, learner) seconds
    for turn in range(turns * len(kinds)):
        kind = kinds[turn % len(kinds)]
        for _ in range(per_turn):
            if kind != "learner alone":
                start = time.perf_counter()
                sampler_step()
                spent[kind][0] += time.perf_counter() - start
            if kind != "sampler alone":
                start = time.perf_counter()
                learner_step()
                spent[kind][1] += time.perf_counter() - start
    exp.close()
    n = turns * per_turn
    alone_s, alone_l = spent["sampler alone"][0] / n, spent["learner alone"][1] / n
    loop_s, loop_l = (v / n for v in spent["sampler then learner"])
    label = f" ({', '.join(pdts_sets)})" if pdts_sets else ""
    note = f"{n} iterations each, turns of {per_turn} rotated; pdts at {_code()}"
    return [("sinusoid: ERM learner step alone", alone_l, None, note),
            (f"sinusoid: PDTS{label} sampler step alone", alone_s, None, ""),
            (f"sinusoid: in the loop, PDTS{label} sampler step", loop_s, None, ""),
            ("sinusoid: in the loop, the learner step after it", loop_l, None,
             f"+{(loop_l - alone_l) * 1e3:.3f} ms"),
            (f"sinusoid: PDTS{label}'s cost per iteration in the loop / alone",
             loop_s + loop_l - alone_l, None,
             f"x{(loop_s + loop_l - alone_l) / alone_s:.2f} of its step alone")]


def sinusoid_ratio(iterations: int, repeats: int, pdts_sets: Sequence[str] = ()
                   ) -> tuple[str, float, str, str]:
    """Whole default-preset sinusoid runs of ERM and PDTS (with `pdts_sets` as `--set`s),
    interleaved; ratio of best totals, and the spread of the ratios of the interleaved pairs
    (run r of PDTS over run r of ERM): on this machine one best-of-3 moves by about 0.1
    between measurements minutes apart, so a ratio near the target needs its spread beside it."""
    totals: dict[str, list[float]] = {"erm": [], "pdts": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            for method in ("erm", "pdts"):
                run_dir = Path(tmp) / f"{method}{r}"
                extra = [a for kv in pdts_sets for a in ("--set", kv)] if method == "pdts" else []
                subprocess.run([sys.executable, "-m", "pdts", "run", "sinusoid", "--method",
                                method, "--seed", "0", "--run-dir", str(run_dir), "--quiet",
                                "--set", f"iterations={iterations}", *extra], check=True,
                               stdout=subprocess.DEVNULL)
                timing = json.loads((run_dir / "result.json").read_text())["timing"]
                totals[method].append(timing["train_s"] + timing["eval_s"]
                                      + timing.get("checkpoint_s", 0.0))
    best = {method: min(values) for method, values in totals.items()}
    ratio = best["pdts"] / best["erm"]
    pairs = sorted(p / e for p, e in zip(totals["pdts"], totals["erm"]))
    verdict = "<= x1.25 " + ("(met)" if ratio <= 1.25 else "(MISSED)")
    label = f"PDTS ({', '.join(pdts_sets)})" if pdts_sets else "PDTS"
    spread = (f"; pair ratios x{pairs[0]:.3f} / x{float(np.median(pairs)):.3f} / x{pairs[-1]:.3f}"
              " (min / median / max)" if len(pairs) > 1 else "")
    return (f"sinusoid run, {iterations} iterations: {label} / ERM total time", ratio, verdict,
            f"ERM {best['erm']:.1f} s, PDTS {best['pdts']:.1f} s (best of {repeats}){spread}")


if __name__ == "__main__":
    main()
