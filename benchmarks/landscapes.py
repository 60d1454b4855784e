"""Run the landscape suite: families x methods x budgets x seeds, one JSON line per run.

    python benchmarks/landscapes.py --quick
    python benchmarks/landscapes.py                       # the full grid (5 methods, 3 budgets, 5 seeds)
    python benchmarks/landscapes.py --quick --method pdts --settings '{"gamma": 2}' --label pdts-g2
    python benchmarks/landscapes.py --quick --variant 'pdts-g2=pdts:{"gamma": 2}' --methods erm pdts
    python benchmarks/landscapes.py --quick --plots docs/figures/landscapes

Results go to `--out` (default runs/landscapes/results.jsonl); runs already there (same family,
label, settings, mode, B, seed, budget) are skipped, so an interrupted grid resumes. The budgets
of one (family, method, seed) are checkpoints of one run: samplers do not know their budget, so
this equals separate runs (tests/landscapes/test_harness.py checks it). Prints a markdown table per
family and a summary line per method against ERM. `ms/it` is the sampler's own time
(sample + update), measured while `--workers` processes share the machine.
"""

from __future__ import annotations

import os
import subprocess

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one BLAS thread per worker, set before numpy loads

import argparse  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from pdts.errors import InputDataError  # noqa: E402
from pdts.landscapes import available_families, get_family, run_landscape  # noqa: E402
from pdts.landscapes.aggregate import aggregate, family_table, summary_lines  # noqa: E402
from pdts.samplers import parse_variant  # noqa: E402

DEFAULT_METHODS = ["erm", "drm", "gdrm", "mpts", "pdts"]
FULL = {"budgets": [50, 200, 1000], "seeds": [0, 1, 2, 3, 4]}
QUICK = {"budgets": [50, 200], "seeds": [0, 1, 2]}


def _settings_key(settings: dict[str, Any]) -> str:
    return json.dumps(settings, sort_keys=True)


def parse_variants(args: argparse.Namespace) -> list[tuple[str, str, dict[str, Any]]]:
    """(label, method, settings) for every method to run."""
    variants = [(m, m, {}) for m in args.methods]
    for text in args.variant:
        try:
            variants.append(parse_variant(text))
        except InputDataError as exc:
            raise SystemExit(f"landscapes: error: --variant: {exc}") from exc
    if args.method:
        settings = _json_settings(args.settings or "{}", "--settings")
        label = args.label or (args.method + (_settings_key(settings) if settings else ""))
        variants.append((label, args.method, settings))
    elif args.settings or args.label:
        raise SystemExit("landscapes: error: --settings/--label need --method")
    labels = [v[0] for v in variants]
    if len(set(labels)) != len(labels):
        raise SystemExit(f"landscapes: error: labels must be unique; got {labels}")
    return variants


def _json_settings(raw: str, flag: str) -> dict[str, Any]:
    try:
        settings = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise SystemExit(f"landscapes: error: {flag} must be a JSON object; got {raw!r} ({exc})")
    if not isinstance(settings, dict):
        raise SystemExit(f"landscapes: error: {flag} must be a JSON object; got {raw!r}")
    return settings


def code_version() -> str:
    """Short commit of the checkout, + "-dirty" if src/pdts has uncommitted changes ("unknown"
    outside git). Stored with every record: resumed results may come from older code."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "src/pdts"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def _record_key(record: dict[str, Any]) -> tuple:
    return (record["family"], record["label"], _settings_key(record["settings"]), record["mode"],
            record["batch_size"], record["seed"], record["budget"])


def read_records(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines():
        if line.strip():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut by an interruption: that run reruns
                continue
    return records


def run_job(job: dict[str, Any]) -> list[dict[str, Any]] | str:
    """One trajectory to the largest missing budget; a record per requested budget, or the
    error message of a run that failed (not written, so the next invocation retries it)."""
    budgets = sorted(job["budgets"])
    start = time.perf_counter()
    try:
        result = run_landscape(
            job["family"], job["method"], budget=budgets[-1], batch_size=job["batch_size"],
            seed=job["seed"], settings=job["settings"], mode=job["mode"],
            checkpoints=budgets[:-1],
        )
    except Exception as exc:  # noqa: BLE001 - one broken sampler must not stop the grid
        return f"{job['family']} / {job['label']} / seed {job['seed']}: {type(exc).__name__}: {exc}"
    wall = time.perf_counter() - start
    by_budget = {**result["checkpoints"], str(budgets[-1]): result["final"]}
    return [{
        "family": job["family"], "label": job["label"], "method": job["method"],
        "settings": job["settings"], "mode": job["mode"], "batch_size": job["batch_size"],
        "seed": job["seed"], "budget": b, "metrics": by_budget[str(b)],
        "initial": result["initial"], "eta": result["eta"],
        "trajectory_budget": budgets[-1], "trajectory_wall_s": wall, "code": job["code"],
    } for b in budgets]


def plot_job(job: dict[str, Any]) -> tuple[str, str, Any, Any] | None:
    try:
        result = run_landscape(job["family"], job["method"], budget=job["budget"],
                               batch_size=job["batch_size"], seed=0, settings=job["settings"],
                               mode=job["mode"], record_picks=True)
    except Exception:  # noqa: BLE001 - the grid above already reported it
        return None
    return job["family"], job["label"], result["picks"], result["pick_weights"]


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)


def _map(function, jobs: list[dict[str, Any]], workers: int):
    if workers <= 1:
        _init_worker()
        yield from map(function, jobs)
        return
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, initializer=_init_worker) as pool:
        yield from pool.imap_unordered(function, jobs, chunksize=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--families", nargs="+", default=available_families(),
                        choices=available_families(), metavar="FAMILY")
    parser.add_argument("--methods", nargs="*", default=DEFAULT_METHODS)
    parser.add_argument("--method", help="one more method, run with --settings under --label")
    parser.add_argument("--settings", help="JSON settings for --method")
    parser.add_argument("--label", help="row label for --method (default: method+settings)")
    parser.add_argument("--variant", action="append", default=[],
                        help="LABEL=METHOD[:JSON], repeatable")
    parser.add_argument("--budgets", nargs="+", type=int)
    parser.add_argument("--seeds", nargs="+", type=int)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--mode", choices=("learning", "stationary"), default="learning")
    parser.add_argument("--quick", action="store_true",
                        help=f"budgets {QUICK['budgets']}, seeds {QUICK['seeds']}")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/landscapes/results.jsonl"))
    parser.add_argument("--plots", type=Path, metavar="DIR",
                        help="also draw each family's risk map with every method's picks (seed 0)")
    parser.add_argument("--plot-budget", type=int, default=200)
    args = parser.parse_args(argv)
    grid = QUICK if args.quick else FULL
    budgets = sorted(set(args.budgets or grid["budgets"]))
    seeds = args.seeds if args.seeds is not None else grid["seeds"]
    variants = parse_variants(args)
    if min(budgets) < 1 or args.batch_size < 1:
        raise SystemExit("landscapes: error: budgets and --batch-size must be >= 1")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    existing = read_records(args.out)
    done = {_record_key(r) for r in existing}
    jobs = []
    code = code_version()
    for family in args.families:
        for label, method, settings in variants:
            for seed in seeds:
                base = {"family": family, "label": label, "settings": settings,
                        "mode": args.mode, "batch_size": args.batch_size, "seed": seed}
                missing = [b for b in budgets if _record_key({**base, "budget": b}) not in done]
                if missing:
                    jobs.append({**base, "method": method, "budgets": missing, "code": code})
    # longest first, so the two workers finish together
    jobs.sort(key=lambda j: -max(j["budgets"]) * (50 if j["method"] not in ("erm", "drm", "gdrm")
                                                  else 1))
    print(f"landscapes: {len(jobs)} runs to do ({len(existing)} records already in {args.out})",
          file=sys.stderr)
    start = time.perf_counter()
    failures: list[str] = []
    with args.out.open("a") as handle:
        for i, records in enumerate(_map(run_job, jobs, args.workers), 1):
            if isinstance(records, str):
                failures.append(records)
                print(f"landscapes: run failed: {records}", file=sys.stderr)
                continue
            for record in records:
                handle.write(json.dumps(record) + "\n")
            handle.flush()
            if i % 20 == 0 or i == len(jobs):
                print(f"landscapes: {i}/{len(jobs)} runs, {time.perf_counter() - start:.0f} s",
                      file=sys.stderr)
    wall = time.perf_counter() - start

    wanted = {(label, _settings_key(settings)) for label, _, settings in variants}
    wanted.add(("erm", _settings_key({})))  # the reference, if the file has it
    records = [r for r in read_records(args.out)
               if (r["label"], _settings_key(r["settings"])) in wanted and r["seed"] in seeds
               and r["family"] in args.families]
    stats = aggregate(records)
    labels = [label for label, _, _ in variants]
    if "erm" not in labels and any(r["label"] == "erm" for r in records):
        labels = ["erm"] + labels
    print(f"# Landscapes ({args.mode}, B = {args.batch_size}, seeds {seeds})\n")
    print("CVaR_0.9 / CVaR_0.5 / mean: the final TRUE risk on the held-out set (lower is better); "
          "vs ERM: relative CVaR_0.9 ± s.e.; picked / trained: mean true risk of evaluated / "
          "weight-trained tasks over a uniform batch's (> 1 = harder tasks); top-10%: share of "
          "evaluated tasks in the current worst decile; PCC: risk model vs true held-out risk at "
          "the end; ms/it: sampler time per iteration.\n")
    for family in args.families:
        fam = get_family(family)
        print(f"## {family}: {fam.description} (noise: {fam.noise.describe()})\n")
        print(family_table(stats, family, labels, mode=args.mode, batch_size=args.batch_size,
                           budgets=budgets))
        print()
    versions = sorted({r.get("code", "unknown") for r in records})
    if len(versions) > 1:
        print(f"**Warning**: these records come from {len(versions)} code versions {versions}; "
              "use a new --out to compare samplers on one version.\n")
    print("## Summary (final CVaR_0.9 against ERM)\n")
    print("\n".join(summary_lines(stats, args.families, labels, mode=args.mode,
                                  batch_size=args.batch_size, budgets=budgets)))
    print(f"\nwall time of this invocation's runs: {wall:.0f} s for {len(jobs)} runs on "
          f"{args.workers} worker(s)")
    if failures:
        print(f"\n{len(failures)} run(s) FAILED (not in the tables; rerun to retry):")
        print("\n".join(f"- {message}" for message in failures))

    if args.plots:
        from pdts.landscapes.plots import plot_family

        plot_jobs = [{"family": f, "label": label, "method": method, "settings": settings,
                      "mode": args.mode, "batch_size": args.batch_size,
                      "budget": args.plot_budget}
                     for f in args.families for label, method, settings in variants]
        picks: dict[str, dict[str, Any]] = {f: {} for f in args.families}
        for drawn in _map(plot_job, plot_jobs, args.workers):
            if drawn is not None:
                family, label, tasks, weights = drawn
                picks[family][label] = (tasks, weights)
        args.plots.mkdir(parents=True, exist_ok=True)
        for family in args.families:
            ordered = {label: picks[family][label] for label in labels if label in picks[family]}
            path = plot_family(get_family(family), ordered, args.plots / f"{family}.png",
                               budget=args.plot_budget, batch_size=args.batch_size)
            print(f"plot: {path}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
