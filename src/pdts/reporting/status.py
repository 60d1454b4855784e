"""`pdts status DIR`: where every run below DIR stands, finished or not.

`pdts report` aggregates finished runs only; a grid that runs for hours needs a look at its
unfinished ones too: which are running now, which stopped (to `--resume`), how far each has got
and what its latest evaluation says. Read-only: nothing is locked or written. A live writer is
seen through the kernel's lock table, so on this machine only; an unfinished run last written
by another machine (a cluster worker on a shared file system) is shown with that machine, its
pid and the age of its latest record.
"""

from __future__ import annotations

import contextlib
import math
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pdts.errors import InputDataError, PDTSError
from pdts.runs import RunDir

#: evaluation columns, in this order, when a run logs them (the split is the result's metric
#: split: `test` for every built-in benchmark)
EVAL_COLUMNS = ("mean", "cvar0.9", "success")


@dataclass
class RunStatus:
    """One run directory's state, read from its files."""

    path: Path
    # "finished", "running" (a live writer on this machine), "elsewhere" (unfinished, last
    # written by a process on another machine, whose liveness this machine cannot see),
    # "stopped" or "damaged"
    state: str
    pid: int | None
    iteration: int | None  # the budget counter of the latest record
    budget: int | None  # None when the benchmark is unknown here
    evals: list[dict[str, Any]] = field(default_factory=list)  # every evaluation record
    pearson: float | None = None  # the latest training record's risk-model correlation
    host: str | None = None  # the other machine of an "elsewhere" run
    idle_s: float | None = None  # seconds since its metrics file was last written


def _records(run: RunDir) -> list[dict[str, Any]]:
    """`metrics.jsonl`'s records; a torn last line (a crash mid-write) is skipped."""
    records = []
    for line in run.read_metrics():
        if isinstance(line, dict):
            records.append(line)
    return records


def _budget(run: RunDir, config: dict[str, Any]) -> int | None:
    if run.finished:
        try:
            return int(run.read_result()["budget"])
        except (PDTSError, KeyError, TypeError, ValueError):
            pass
    from pdts.benchmarks.registry import get_benchmark

    try:
        bench = get_benchmark(str(config.get("benchmark")))
        value = bench.config_class.upgrade(config).get(bench.budget_field)
    except PDTSError:  # a benchmark registered by code that is not loaded here
        return None
    return int(value) if isinstance(value, (int, float)) else None


def run_status(path: str | Path) -> RunStatus:
    run = RunDir(path)
    pid = run.writer_pid()
    try:
        config = run.read_config()
        records = _records(run)
    except PDTSError:  # RunDir's readers name the file: missing, unreadable or not JSON
        # one damaged run must not hide the others; `pdts report` names what is wrong with it
        return RunStatus(run.path, "damaged", pid, None, None)
    state = "finished" if run.finished else ("running" if pid is not None else "stopped")
    host = idle = None
    owner = run.lock_owner() if state == "stopped" else None
    if owner is not None and owner[1] not in (None, socket.gethostname()):
        # on a shared file system a run of another machine (a Ray worker) may be alive: say
        # whose it is and how fresh its records are, rather than calling it stopped
        state, pid, host = "elsewhere", owner[0], owner[1]
        with contextlib.suppress(OSError):
            idle = max(0.0, time.time() - run.metrics_path.stat().st_mtime)
    iterations = [r["iteration"] for r in records if isinstance(r.get("iteration"), int)]
    pearsons = [r["pearson"] for r in records
                if r.get("kind") == "train" and isinstance(r.get("pearson"), (int, float))]
    return RunStatus(run.path, state, pid, max(iterations) if iterations else None,
                     _budget(run, config), [r for r in records if r.get("kind") == "eval"],
                     pearsons[-1] if pearsons else None, host, idle)


def collect(root: str | Path) -> list[RunStatus]:
    """Every started run directory below `root` (those with a `config.json`), sorted."""
    root = Path(root)
    if not root.is_dir():
        raise InputDataError(f"`dir` must be an existing directory of runs; got {root}")
    return [run_status(p.parent) for p in sorted(root.rglob("config.json"))]


def _age(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


def _number(value: Any) -> str:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return "-"
    if not math.isfinite(value):
        return str(value)
    return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.3e}"


def _name(root: Path, status: RunStatus) -> str:
    return str(status.path.relative_to(root)) if status.path != root else status.path.name


def _count(value: Any) -> str:
    return str(value) if isinstance(value, int) and not isinstance(value, bool) else "-"


def _columns(evals: list[dict[str, Any]], split: str) -> list[str]:
    return [c for c in EVAL_COLUMNS if any(f"{split}_{c}" in e for e in evals)]


def render(root: str | Path, statuses: list[RunStatus], *, curves: bool = False,
           split: str = "test") -> str:
    """A markdown table, a row per run; with `curves`, every run's evaluations below it."""
    root = Path(root)
    every = [e for s in statuses for e in s.evals]
    columns = _columns(every, split)
    head = ["run", "state", "progress", "last evaluation at",
            *(f"{split} {c}" for c in columns), "pearson"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in statuses:
        name = _name(root, s)
        state = f"running (pid {s.pid})" if s.state == "running" else s.state
        if s.state == "elsewhere":
            age = "" if s.idle_s is None else f", last record {_age(s.idle_s)} ago"
            state = f"on {s.host} (pid {s.pid}{age})"
        if s.iteration is None:
            progress = "not started"
        elif s.budget:
            progress = f"{s.iteration} / {s.budget} ({100 * s.iteration / s.budget:.0f} %)"
        else:
            progress = str(s.iteration)
        last = s.evals[-1] if s.evals else {}
        cells = [name, state, progress, _count(last.get("iteration")),
                 *(_number(last.get(f"{split}_{c}")) for c in columns), _number(s.pearson)]
        lines.append("| " + " | ".join(cells) + " |")
    counts = {k: sum(s.state == k for s in statuses)
              for k in ("finished", "running", "elsewhere", "stopped", "damaged")}
    summary = (f"{len(statuses)} run(s): {counts['finished']} finished, {counts['running']} "
               f"running, {counts['stopped']} stopped (continue those with --resume)")
    if counts["elsewhere"]:
        summary += (f", {counts['elsewhere']} last written on another machine (running or "
                    "stopped there: its `pdts status` can tell)")
    if counts["damaged"]:
        summary += f", {counts['damaged']} damaged (`pdts report` says what is wrong)"
    lines += ["", summary]
    if curves:
        for s in statuses:
            name = _name(root, s)
            cols = _columns(s.evals, split)
            lines += ["", f"### {name}", "", "| iteration | " + " | ".join(
                f"{split} {c}" for c in cols) + " |", "|---|" + "---|" * len(cols)]
            lines += ["| " + " | ".join([_count(e.get("iteration")),
                                         *(_number(e.get(f"{split}_{c}")) for c in cols)]) + " |"
                      for e in s.evals]
    return "\n".join(lines)
