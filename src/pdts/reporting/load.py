"""Find the finished runs below a directory and read their config, result and metrics.

A damaged `config.json` or `result.json` stops the report with an error naming the file: the run
store writes both atomically, so a half file means it was edited or the disk failed, and leaving
that seed out of a mean without a word would change the table silently. A `metrics.jsonl` that is
missing, empty or cut short only costs curves, so it is reported with a `ReportWarning` and the run
stays in the tables.
"""

from __future__ import annotations

import json
import sys
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pdts.errors import InputDataError
from pdts.reporting.schema import Metadata, read_metadata, record
from pdts.runs import RunDir, finished_runs, unfinished_runs


class ReportWarning(UserWarning):
    """Something in the runs that the report could not use in full."""


_PACKAGE = str(Path(__file__).parent)


def warn(message: str) -> None:
    """Emit a `ReportWarning` attributed to the first caller outside this package, so it points
    at the user's `write_report` call rather than at reporting's internals."""
    level, frame = 2, sys._getframe(1)
    while frame is not None and frame.f_code.co_filename.startswith(_PACKAGE):
        level, frame = level + 1, frame.f_back
    warnings.warn(message, ReportWarning, stacklevel=level)


@dataclass(frozen=True)
class Run:
    path: Path
    config: dict[str, Any]
    result: dict[str, Any]
    metrics: list[dict[str, Any]]
    meta: Metadata

    @property
    def benchmark(self) -> str:
        return str(self.result.get("benchmark", self.config.get("benchmark", "?")))

    @property
    def method(self) -> str:
        return str(self.result.get("method", self.config.get("method", "?")))

    @property
    def label(self) -> str:
        return str(self.result.get("label") or self.config.get("label") or self.method)


def relabel(run: Run, label: str) -> Run:
    """`run` reported under `label` (its files are untouched)."""
    return replace(run, result={**run.result, "label": label})


def load_runs(root: str | Path) -> list[Run]:
    """Every finished run directory below `root` (unfinished ones are listed by `pending`)."""
    root = Path(root)
    if not root.is_dir():
        raise InputDataError(f"`dir` must be an existing directory of runs; got {root}")
    return [read_run(p) for p in finished_runs(root)]


def pending(root: str | Path) -> list[Path]:
    """Run directories that were started but have no result yet."""
    return unfinished_runs(root)


def read_run(path: str | Path) -> Run:
    run_dir = RunDir(path)
    config = _read_object(run_dir.config_path) if run_dir.started else {}
    result = _read_object(run_dir.result_path)
    final = record(result, "final")
    metrics = read_metrics(run_dir.metrics_path,
                           final_iteration=final.get("iteration") if final else None)
    meta = read_metadata(result, metrics, run_dir.result_path)
    if meta.legacy and result.get("ood"):
        warn(f"{run_dir.result_path} has an out-of-distribution block but no "
             "`metadata` (an older result); its OOD plot is left out")
    return Run(run_dir.path, config, result, metrics, meta)


def _read_object(path: Path) -> dict[str, Any]:
    try:
        value = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InputDataError(
            f"`{path}` must be valid JSON; it is damaged ({exc.msg} at line {exc.lineno}, "
            f"column {exc.colno}). Run files are written atomically, so it was edited or cut "
            "by a disk error: restore it, or delete the run directory and run it again"
        ) from exc
    if not isinstance(value, dict):
        raise InputDataError(f"`{path}` must hold a JSON object; got {type(value).__name__}")
    return value


def read_metrics(path: Path, *, final_iteration: int | None = None) -> list[dict[str, Any]]:
    """The records of `metrics.jsonl`, warning when it is missing, empty or cut short.

    A line that is not a JSON object is skipped (a crash can tear the last one); a stream whose
    last evaluation comes before the result's final one lost its tail.
    """
    if not path.exists() or path.stat().st_size == 0:
        what = "missing" if not path.exists() else "empty"
        warn(f"{path} is {what}: this run has no learning curves")
        return []
    records, bad = [], []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        try:
            item = json.loads(line)
        except json.JSONDecodeError:
            item = None
        if isinstance(item, dict):
            records.append(item)
        elif line.strip():
            bad.append(number)
    if bad:
        warn(f"{path}: skipped {len(bad)} unreadable line(s) (line "
             f"{', '.join(map(str, bad[:5]))}{', ...' if len(bad) > 5 else ''}); "
             "the file was cut short or damaged")
    evals = [r["iteration"] for r in records if r.get("kind") == "eval" and "iteration" in r]
    if final_iteration is not None and (not evals or max(evals) < final_iteration):
        last = f"at iteration {max(evals)}" if evals else "before any evaluation"
        warn(f"{path} ends {last}, but the final evaluation is at iteration "
             f"{final_iteration}: its learning curves are cut short")
    return records
