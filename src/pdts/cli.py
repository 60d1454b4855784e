"""The `pdts` command line: run one experiment, a grid of them, or report on finished runs.

    pdts list
    pdts run sinusoid --method pdts --seed 0 --set iterations=2000 --out runs/quick
    pdts grid sinusoid --methods erm pdts --seeds 0 1 --out runs/quick --resume
    pdts grid sinusoid --methods pdts --seeds 0 1 2 --sweep gamma=0,0.5,1,2 --out runs/gamma
    pdts report runs/quick
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from pdts.errors import InputDataError, PDTSError


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    from pdts.benchmarks.base import parse_value

    overrides: dict[str, Any] = {}
    if args.config:
        path = Path(args.config)
        if not path.exists():
            raise InputDataError(f"`--config` must be an existing JSON/TOML file; got {path}")
        text = path.read_text()
        if path.suffix == ".toml":
            import tomllib  # Python >= 3.11

            overrides.update(tomllib.loads(text))
        else:
            overrides.update(json.loads(text))
    for item in args.set or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputDataError(f"`--set` must look like key=value; got {item!r}")
        overrides[key] = parse_value(value)
    return overrides


def _sweeps(items: list[str] | None) -> dict[str, list[Any]]:
    from pdts.benchmarks.base import parse_value

    sweeps: dict[str, list[Any]] = {}
    for item in items or []:
        key, sep, values = item.partition("=")
        if not sep or not values:
            raise InputDataError(f"`--sweep` must look like key=v1,v2,...; got {item!r}")
        sweeps[key] = [parse_value(v) for v in values.split(",")]
    return sweeps


def _backend(args: argparse.Namespace):
    from pdts.grid import LocalBackend, RayBackend, SerialBackend

    if args.backend == "serial":
        return SerialBackend()
    if args.backend == "ray":
        return RayBackend(address=args.ray_address)
    return LocalBackend(args.workers)


def cmd_list(args: argparse.Namespace) -> int:
    from pdts.benchmarks.registry import available_benchmarks
    from pdts.samplers import available_samplers

    print("benchmarks:", " ".join(available_benchmarks()))
    print("methods:   ", " ".join(available_samplers()))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from pdts.grid import RunSpec, SerialBackend, run_grid, run_label

    label = run_label(args.method, {}, args.tag)
    run_dir = args.run_dir or str(Path(args.out) / label / f"seed{args.seed}")
    spec = RunSpec(args.benchmark, args.method, args.seed, run_dir, args.preset, _overrides(args),
                   label)
    [summary] = run_grid([spec], SerialBackend(), resume=args.resume,
                         show_progress=not args.quiet)
    return _print_summaries([summary])


def cmd_grid(args: argparse.Namespace) -> int:
    from pdts.grid import build_grid, run_grid

    specs = build_grid(args.benchmark, args.methods, args.seeds, args.out, preset=args.preset,
                       overrides=_overrides(args), sweeps=_sweeps(args.sweep), tag=args.tag)
    summaries = run_grid(specs, _backend(args), resume=args.resume, show_progress=not args.quiet)
    return _print_summaries(summaries)


def _print_summaries(summaries: list[dict[str, Any]]) -> int:
    failed = [s for s in summaries if s["status"] == "failed"]
    for s in summaries:
        extra = f" in {s['seconds']:.0f} s" if s.get("seconds") else ""
        print(f"{s['status']:>20}{extra}: {s['run_dir']}")
    for s in failed:
        print(f"\n--- {s['run_dir']} failed ---\n{s['error']}", file=sys.stderr)
    return 1 if failed else 0


def cmd_report(args: argparse.Namespace) -> int:
    from pdts.report import write_report

    paths = write_report(args.dir, out=args.out, plots=not args.no_plots)
    print(Path(paths["markdown"]).read_text())
    for name, path in paths.items():
        if name != "markdown":
            print(f"plot: {path}")
    print(f"report: {paths['markdown']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pdts", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list benchmarks and methods").set_defaults(func=cmd_list)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("benchmark", help="benchmark name, e.g. sinusoid")
        p.add_argument("--preset", default="default", help="default (ours) or paper")
        p.add_argument("--set", action="append", metavar="KEY=VALUE",
                       help="override a config key or sampler setting (repeatable)")
        p.add_argument("--config", help="JSON or TOML file of overrides")
        p.add_argument("--out", default="runs", help="root directory of run directories")
        p.add_argument("--resume", action="store_true",
                       help="continue interrupted runs and skip finished ones")
        p.add_argument("--tag", default="", help="suffix for the run label")
        p.add_argument("--quiet", action="store_true", help="no progress bar")

    run = sub.add_parser("run", help="run one (benchmark, method, seed)")
    common(run)
    run.add_argument("--method", required=True)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--run-dir", help="exact run directory (default OUT/LABEL/seedSEED)")
    run.set_defaults(func=cmd_run)

    grid = sub.add_parser("grid", help="run methods x seeds (x sweeps) in parallel")
    common(grid)
    grid.add_argument("--methods", nargs="+", required=True)
    grid.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    grid.add_argument("--sweep", action="append", metavar="KEY=V1,V2",
                      help="sweep a setting over values (repeatable; the product is run)")
    grid.add_argument("--workers", type=int, default=None, help="worker processes (default: cores)")
    grid.add_argument("--backend", choices=["local", "serial", "ray"], default="local")
    grid.add_argument("--ray-address", default=None, help="Ray cluster address (ray backend)")
    grid.set_defaults(func=cmd_grid)

    report = sub.add_parser("report", help="aggregate run directories into tables and plots")
    report.add_argument("dir", help="directory containing run directories (searched recursively)")
    report.add_argument("--out", default=None,
                        help="where to write report.md and plots (default DIR)")
    report.add_argument("--no-plots", action="store_true")
    report.set_defaults(func=cmd_report)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except PDTSError as exc:
        print(f"pdts: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
