"""`write_report`: load the finished runs below a directory, write `report.md` and the plots."""

from __future__ import annotations

from pathlib import Path

from pdts.errors import InputDataError
from pdts.reporting.aggregate import (
    BOOTSTRAP_SEED, CONFIDENCE, RESAMPLES, check_groups, group_runs,
)
from pdts.reporting.cut import cut_at
from pdts.reporting.load import load_runs, pending, relabel, warn
from pdts.reporting.markdown import render
from pdts.runs import atomic_write_bytes


def write_report(root: str | Path, *, out: str | Path | None = None, plots: bool = True,
                 resamples: int = RESAMPLES, confidence: float = CONFIDENCE,
                 seed: int = BOOTSTRAP_SEED, rename: dict[str, str] | None = None,
                 at: int | None = None, span_from: int | None = None, reference: str = "erm"
                 ) -> dict[str, str]:
    """Write `report.md` (and PNG plots) for the runs below `root`; returns the written paths.

    Args:
        out: where to write (default `root`).
        plots: also write the figures (needs matplotlib).
        resamples, confidence, seed: of the bootstrap intervals in the tables.
        rename: label -> label to report it under (runs of one configuration made under
            different labels, e.g. by a sweep and by a later `--tag`, become one row). The run
            folders are not changed.
        at: report every run as it stood at its first evaluation at or past this iteration
            (`pdts.reporting.cut.cut_at`), so runs of different budgets compare point by point;
            runs that ended before it are left out with a warning.
        span_from: also table each metric averaged over the evaluations from this iteration
            to the final one (or to `at`), per label and paired by seed.
        reference: the label the paired differences are taken against.

    Raises:
        InputDataError: if `root` holds no finished run, or a run's config/result is damaged.

    Warns:
        ReportWarning: for runs whose metrics are missing, empty or cut short, and groups whose
            runs are not comparable point by point.
    """
    root = Path(root)
    runs = load_runs(root)
    if rename:
        unknown = sorted(set(rename) - {r.label for r in runs})
        if unknown:
            raise InputDataError(f"`rename` labels must name runs under {root}; got unknown "
                                 f"{unknown}")
        runs = [relabel(r, rename[r.label]) if r.label in rename else r for r in runs]
    if not runs:
        raise InputDataError(
            f"`dir` must contain finished runs (result.json); found none in {root}")
    if span_from is not None and (isinstance(span_from, bool) or not isinstance(span_from, int)
                                  or span_from < 0):
        raise InputDataError(f"`span_from` must be an iteration (an integer >= 0); got "
                             f"{span_from!r}")
    if at is not None:
        cut = [(r, cut_at(r, at)) for r in runs]
        short = [r for r, c in cut if c is None]
        if short:
            warn(f"{len(short)} run(s) have no evaluation at or past iteration {at} and are "
                 "left out: " + ", ".join(str(r.path.relative_to(root)) for r in short[:10]))
        runs = [c for _, c in cut if c is not None]
        if not runs:
            raise InputDataError(f"`at` must be a point some run reached; no run under {root} "
                                 f"has an evaluation at or past iteration {at}")
    out = Path(out) if out is not None else root
    groups = group_runs(runs)
    check_groups(groups)
    paths: dict[str, str] = {}
    if plots:
        from pdts.reporting.plots import plot_benchmark

        for bench, by_label in groups.items():
            paths.update(plot_benchmark(bench, by_label, out))
    text = render(root, groups, pending(root), reference=reference, span_from=span_from,
                  cut_at=at, resamples=resamples, confidence=confidence, seed=seed)
    if paths:
        text += "\n" + "\n".join(f"![{name}]({Path(p).name})" for name, p in paths.items()) + "\n"
    report_path = out / "report.md"
    atomic_write_bytes(report_path, text.encode())
    return {"markdown": str(report_path), **paths}
