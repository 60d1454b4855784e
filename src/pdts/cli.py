"""The `pdts` command line: run one experiment, a grid of them, or report on finished runs.

    pdts list
    pdts list sinusoid --method pdts
    pdts run sinusoid --method pdts --seed 0 --set iterations=2000 eval_every=200 --out runs/quick
    pdts grid sinusoid --methods erm pdts --seeds 0 1 --out runs/quick --resume
    pdts grid sinusoid --methods pdts --seeds 0 1 2 --sweep gamma=0,0.5,1,2 --out runs/gamma
    pdts report runs/quick
    pdts export runs/quick results/quick      # result files only, to commit or copy off
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import Any, NoReturn

from pdts.errors import InputDataError, PDTSError


_RESERVED = ("benchmark", "method", "seed", "preset")


class _Parser(argparse.ArgumentParser):
    """argparse with the one-line error format of every other pdts error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"pdts: error: {message} (see `{self.prog} --help`)\n")


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1; got {text!r}")
    return value


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    from pdts.benchmarks.base import parse_value

    overrides: dict[str, Any] = {}
    if args.config:
        path = Path(args.config)
        if not path.is_file():
            raise InputDataError(f"`--config` must be an existing JSON/TOML file; got {path}")
        text = path.read_text()
        if path.suffix == ".toml":
            import tomllib  # Python >= 3.11

            try:
                loaded = tomllib.loads(text)
            except tomllib.TOMLDecodeError as exc:
                raise InputDataError(f"`--config` {path} must be valid TOML; {exc}") from exc
        else:
            try:
                loaded = json.loads(text)
            except json.JSONDecodeError as exc:
                raise InputDataError(
                    f"`--config` {path} must be valid JSON; {exc.msg} at line {exc.lineno}"
                ) from exc
        if not isinstance(loaded, dict):
            raise InputDataError(
                f"`--config` {path} must hold an object of key: value overrides; got "
                f"{type(loaded).__name__}"
            )
        overrides.update(loaded)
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
        if not sep or not key or not values:
            raise InputDataError(f"`--sweep` must look like key=v1,v2,...; got {item!r}")
        if key in sweeps:
            raise InputDataError(f"`--sweep` must name each key once; got {key!r} twice")
        sweeps[key] = [parse_value(v) for v in values.split(",")]
    return sweeps


def _backend(args: argparse.Namespace):
    from pdts.grid import LocalBackend, RayBackend, SerialBackend

    if args.backend == "serial":
        return SerialBackend()
    if args.backend == "ray":
        return RayBackend(address=args.ray_address)
    return LocalBackend(args.workers)


def _settings(bench, method: str, preset: str) -> list[dict[str, Any]]:
    """The benchmark's own description of its `--set` keys, or one read off its config."""
    if hasattr(bench, "settings"):
        return list(bench.settings(method, preset))
    config = bench.resolve(method, 0, preset=preset)

    def flatten(section: dict[str, Any], prefix: str = "") -> list[dict[str, Any]]:
        rows = []
        for key, value in section.items():
            if not prefix and key in _RESERVED:
                continue
            if isinstance(value, dict) and value:
                rows += flatten(value, f"{prefix}{key}.")
            else:
                rows.append({"name": prefix + key, "type": type(value).__name__,
                             "default": value, "help": ""})
        return rows

    return flatten(config)


def cmd_list(args: argparse.Namespace) -> int:
    from pdts.benchmarks.registry import available_benchmarks, get_benchmark
    from pdts.samplers import available_samplers
    from pdts.samplers.registry import available_success_samplers

    if args.benchmark is None:
        print("benchmarks:", " ".join(available_benchmarks()))
        print("methods:   ", " ".join(available_samplers()))
        print("success-rate methods (prompts):", " ".join(available_success_samplers()))
        print("settings:   pdts list BENCHMARK [--method M] [--preset P]")
        return 0
    bench = get_benchmark(args.benchmark)
    rows = _settings(bench, args.method, args.preset)
    print(f"{bench.name} settings for --method {args.method} --preset {args.preset} "
          "(change with --set KEY=VALUE):")
    cells = [(str(r["name"]), str(r.get("type", "")), json.dumps(r.get("default")),
              str(r.get("help", "") or "")) for r in rows]
    widths = [max([len(c[i]) for c in cells] + [len(h)])
              for i, h in enumerate(("name", "type", "default"))]
    for name, kind, default, text in [("name", "type", "default", "help")] + cells:
        print(f"  {name:<{widths[0]}}  {kind:<{widths[1]}}  {default:<{widths[2]}}  {text}"
              .rstrip())
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from pdts.grid import RunSpec, SerialBackend, run_grid, run_label

    label = run_label(args.method, {}, args.tag)
    run_dir = args.run_dir or str(Path(args.out) / label / f"seed{args.seed}")
    spec = RunSpec(args.benchmark, args.method, args.seed, run_dir, args.preset, _overrides(args),
                   label, extend=args.extend)
    [summary] = run_grid([spec], SerialBackend(), resume=args.resume,
                         show_progress=not args.quiet)
    return _print_summaries([summary])


def cmd_grid(args: argparse.Namespace) -> int:
    from pdts.grid import build_grid, run_grid

    specs = build_grid(args.benchmark, args.methods, args.seeds, args.out, preset=args.preset,
                       overrides=_overrides(args), sweeps=_sweeps(args.sweep), tag=args.tag)
    if args.extend:
        specs = [dataclasses.replace(s, extend=True) for s in specs]
    summaries = run_grid(specs, _backend(args), resume=args.resume, show_progress=not args.quiet)
    return _print_summaries(summaries)


def _print_summaries(summaries: list[dict[str, Any]]) -> int:
    """One line per run; user errors stay one line, bugs keep their traceback."""
    failed = [s for s in summaries if s["status"] == "failed"]
    for s in summaries:
        extra = f" in {s['seconds']:.0f} s" if s.get("seconds") else ""
        print(f"{s['status']:>20}{extra}: {s['run_dir']}")
    for s in failed:
        if s.get("user_error"):
            where = "" if s["run_dir"] in s["error"] else f"{s['run_dir']}: "
            print(f"pdts: error: {where}{s['error']}", file=sys.stderr)
        else:
            print(f"\n--- {s['run_dir']} failed ---\n{s['error']}", file=sys.stderr)
    if not failed:
        return 0
    return 2 if all(s.get("user_error") for s in failed) else 1


def _write_report():
    try:
        from pdts.reporting import write_report
    except ImportError as exc:  # before the reporting package exists, the module it replaces
        if exc.name != "pdts.reporting":
            raise
        from pdts.report import write_report
    return write_report


def cmd_report(args: argparse.Namespace) -> int:
    rename = dict(args.rename) if args.rename else None
    paths = _write_report()(args.dir, out=args.out, plots=not args.no_plots, rename=rename,
                            at=args.at, span_from=args.span_from, reference=args.reference)
    print(Path(paths["markdown"]).read_text())
    for name, path in paths.items():
        if name != "markdown":
            print(f"plot: {path}")
    print(f"report: {paths['markdown']}")
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    from pdts.reporting.status import collect, render

    print(render(args.dir, collect(args.dir), curves=args.curves))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from pdts.runs import export_runs

    done = export_runs(args.src, args.dest, overwrite=args.overwrite)
    print(f"exported {len(done.copied)} run(s) to {args.dest}; {len(done.unchanged)} already "
          f"there unchanged")
    if done.unfinished:
        print(f"left out {len(done.unfinished)} unfinished run(s): "
              + ", ".join(str(p) for p in done.unfinished))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pdts", description=__doc__, formatter_class=_Formatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    lister = sub.add_parser("list", formatter_class=_Formatter,
                            help="list benchmarks and methods, or one benchmark's settings")
    lister.add_argument("benchmark", nargs="?", default=None,
                        help="show this benchmark's --set keys with types, defaults and help")
    lister.add_argument("--method", default="pdts", help="method whose settings to show")
    lister.add_argument("--preset", default="default", help="default (ours) or paper")
    lister.set_defaults(func=cmd_list)

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("benchmark", help="benchmark name, e.g. sinusoid (see `pdts list`)")
        p.add_argument("--preset", default="default", help="default (ours) or paper")
        p.add_argument("--set", action="extend", nargs="+", metavar="KEY=VALUE",
                       help="override a config key or sampler setting (repeatable; "
                            "`pdts list BENCHMARK` shows the keys)")
        p.add_argument("--config", help="JSON or TOML file of overrides")
        p.add_argument("--out", default="runs", help="root directory of run directories")
        p.add_argument("--resume", action="store_true",
                       help="continue interrupted runs (finished ones are always skipped)")
        p.add_argument("--extend", action="store_true",
                       help="lengthen runs stored with a smaller budget (the only difference "
                            "from this command's config) and continue them from their last "
                            "checkpoint; refused where the budget also sets something else "
                            "(e.g. a warm-up given as a fraction of it)")
        p.add_argument("--tag", default="", help="suffix for the run label")
        p.add_argument("--quiet", action="store_true", help="no progress bar")

    run = sub.add_parser("run", formatter_class=_Formatter,
                         help="run one (benchmark, method, seed)")
    common(run)
    run.add_argument("--method", required=True,
                     help="task sampler, one of `pdts list`'s methods (e.g. erm, pdts)")
    run.add_argument("--seed", type=int, default=0, help="run seed (every random stream)")
    run.add_argument("--run-dir", help="exact run directory (default OUT/LABEL/seedSEED)")
    run.set_defaults(func=cmd_run)

    grid = sub.add_parser("grid", formatter_class=_Formatter,
                          help="run methods x seeds (x sweeps) in parallel")
    common(grid)
    grid.add_argument("--methods", nargs="+", required=True, metavar="METHOD",
                      help="task samplers to compare (see `pdts list`)")
    grid.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], metavar="SEED",
                      help="run seeds; each method runs once per seed")
    grid.add_argument("--sweep", action="append", metavar="KEY=V1,V2",
                      help="sweep a setting over values (repeatable; the product is run)")
    grid.add_argument("--workers", type=_positive_int, default=None,
                      help="worker processes (default: one per core)")
    grid.add_argument("--backend", choices=["local", "serial", "ray"], default="local",
                      help="where runs execute")
    grid.add_argument("--ray-address", default=None, help="Ray cluster address (ray backend)")
    grid.set_defaults(func=cmd_grid)

    report = sub.add_parser("report", formatter_class=_Formatter,
                            help="aggregate run directories into tables and plots")
    report.add_argument("dir", help="directory containing run directories (searched recursively)")
    report.add_argument("--out", default=None,
                        help="where to write report.md and plots (default DIR)")
    report.add_argument("--no-plots", action="store_true", help="tables only")
    report.add_argument("--rename", nargs=2, action="append", metavar=("OLD", "NEW"),
                        default=None, help="report runs labelled OLD as NEW (repeatable; "
                        "merges runs of one configuration that ran under different labels)")
    report.add_argument("--at", type=int, default=None, metavar="ITERATION",
                        help="report every run at its first evaluation at or past ITERATION "
                        "(env steps for RL), so that runs of different budgets compare")
    report.add_argument("--span-from", type=int, default=None, metavar="ITERATION",
                        help="also table the metrics averaged over the evaluations from "
                        "ITERATION to the final one (RL returns swing between evaluations)")
    report.add_argument("--reference", default="erm",
                        help="label the paired-by-seed differences are taken against")
    report.set_defaults(func=cmd_report)

    status = sub.add_parser("status", formatter_class=_Formatter,
                            help="where each run stands, finished or not: running, stopped, "
                                 "progress, latest evaluation")
    status.add_argument("dir", help="directory containing run directories (searched recursively)")
    status.add_argument("--curves", action="store_true",
                        help="also every run's evaluations, one table per run")
    status.set_defaults(func=cmd_status)

    export = sub.add_parser("export", formatter_class=_Formatter,
                            help="copy finished runs' result files (no checkpoints) elsewhere")
    export.add_argument("src", help="directory of run directories (searched recursively)")
    export.add_argument("dest", help="where the copies go, same relative paths (a run store "
                                     "that `pdts report` reads)")
    export.add_argument("--overwrite", action="store_true",
                        help="replace runs in DEST whose files differ (refused otherwise)")
    export.set_defaults(func=cmd_export)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except PDTSError as exc:
        print(f"pdts: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `pdts ... | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second one at exit
        return 141
    except OSError as exc:
        if exc.filename is None:  # not about a file the user named: a bug, keep the traceback
            raise
        print(f"pdts: error: cannot use `{exc.filename}`: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
