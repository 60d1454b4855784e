"""The markdown report: per benchmark, tables of the final and the selected evaluation, the
bootstrap intervals, and the compute per run; bold marks the best value in each column in the
metric's own direction, among the methods with the most seeds in that column."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from pdts.reporting.aggregate import (
    Cell, Groups, PairedSteps, headline, mean_se, metric_columns, paired_differences,
    paired_steps_to_best, run_series, steps_to_best, table,
)
from pdts.reporting.cut import span_mean
from pdts.reporting.load import Run
from pdts.reporting.schema import record

SOURCES = (("final", "final evaluation"), ("selected", "selected checkpoint"))


def render(root: Path, groups: Groups, waiting: list[Path], *, reference: str = "erm",
           span_from: int | None = None, cut_at: int | None = None, **bootstrap: Any) -> str:
    """The whole report; `bootstrap` holds `resamples`, `confidence` and `seed`.

    `reference` is the label the paired differences are taken against; `span_from` adds the
    metrics averaged over the evaluations from that iteration to the final one; `cut_at` only
    names, in the title, the budget point the runs were cut at (`cut.cut_at`).
    """
    lines = [f"# Report: {root}", ""]
    if cut_at is not None:
        lines += [f"Every run as it stood at its first evaluation at or past iteration {cut_at} "
                  "(`--at`): the final records, curves and paired differences are taken there; "
                  "the out-of-distribution sweep, the per-task finals and the compute, measured "
                  "at a run's end, are left out.", ""]
    for bench, by_label in groups.items():
        runs = [r for rs in by_label.values() for r in rs]
        metric = runs[0].meta.metric
        for source, title in SOURCES:
            with_source = [r for r in runs if record(r.result, source)]
            if not with_source:
                continue
            columns = metric_columns(with_source, source)
            cells = table(by_label, source, columns, **bootstrap)
            heading = f"## {bench}: {title} ({metric.name}, {metric.direction})"
            lines += [heading, ""] + _means(cells, columns, by_label, metric.higher_is_better)
            if any(cell.n > 1 for row in cells.values() for cell in row.values()):
                lines += _intervals(cells, columns, metric.higher_is_better, **bootstrap)
        final_runs = [r for r in runs if record(r.result, "final")]
        if final_runs:
            columns = headline(metric_columns(final_runs, "final"))
            lines += paired(by_label, columns, metric.higher_is_better, reference)
            if span_from is not None:
                lines += span(by_label, columns, metric.higher_is_better, reference, span_from)
        lines += steps(by_label, metric.split, metric.higher_is_better, runs[0].meta.budget_unit)
        lines += risk_model_pcc(by_label)
        lines += timing(by_label)
        lines += code(by_label)
    if waiting:
        lines += [f"{len(waiting)} run(s) not finished (not in the table): "
                  + ", ".join(str(p.relative_to(root)) for p in waiting[:10])
                  + (", ..." if len(waiting) > 10 else ""), ""]
    return "\n".join(lines)


def _short(column: str) -> str:
    return column.split("_", 1)[1]


def _best(cells: dict[str, dict[str, Cell]], column: str, higher: bool, attr: str) -> float:
    """The best value of `column`: in the metric's direction, except a success rate (higher),
    among the rows with the most seeds in it (a method run on one seed while the others have
    five is not marked best on the strength of one draw)."""
    most = max(row[column].n for row in cells.values())
    values = [getattr(row[column], attr) for row in cells.values() if row[column].n == most]
    return max(values) if higher or column.endswith("_success") else min(values)


def _bold(text: str, value: float, best: float) -> str:
    return f"**{text}**" if value == best else text


def _means(cells: dict[str, dict[str, Cell]], columns: list[str],
           by_label: dict[str, list[Run]], higher: bool) -> list[str]:
    units = {r.meta.budget_unit for rs in by_label.values() for r in rs}
    budget = any("budget" in r.result for rs in by_label.values() for r in rs)
    header = ["method", "seeds", *map(_short, columns), "evaluations"]
    if budget:
        header.append(f"budget ({' / '.join(sorted(units))})")
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    best = {c: _best(cells, c, higher, "mean") for c in columns}
    for label, row in cells.items():
        runs = by_label[label]
        n = max(cell.n for cell in row.values()) if row else len(runs)
        values = [_bold(_mean_se(row[c]), row[c].mean, best[c]) for c in columns]
        values.append(_average(r.result.get("evaluations") for r in runs))
        if budget:
            values.append(_average(r.result.get("budget") for r in runs))
        lines.append(f"| {label} | {n} | " + " | ".join(values) + " |")
    return lines + [""]


def _intervals(cells: dict[str, dict[str, Cell]], columns: list[str], higher: bool, *,
               resamples: int, confidence: float, seed: int) -> list[str]:
    level = f"{100 * confidence:g}%"
    lines = [f"{level} stratified-bootstrap intervals over seeds ({resamples} resamples, seed "
             f"{seed}): of the mean, then the interquartile mean (IQM) and its interval; blank "
             "for a single seed.", "",
             "| method | " + " | ".join(f"{_short(c)} CI" for c in columns) + " | "
             + " | ".join(f"{_short(c)} IQM [CI]" for c in columns) + " |",
             "|---" * (2 * len(columns) + 1) + "|"]
    best_mean = {c: _best(cells, c, higher, "mean") for c in columns}
    best_iqm = {c: _best(cells, c, higher, "iqm") for c in columns}
    for label, row in cells.items():
        means = [_bold(_interval(row[c].ci), row[c].mean, best_mean[c]) if row[c].n > 1 else ""
                 for c in columns]
        iqms = [_bold(f"{row[c].iqm:.3f} {_interval(row[c].iqm_ci)}", row[c].iqm, best_iqm[c])
                if row[c].n > 1 else "" for c in columns]
        lines.append(f"| {label} | " + " | ".join(means + iqms) + " |")
    return lines + [""]


def _mean_se(cell: Cell) -> str:
    return _plain(cell.mean, cell.se)


def _plain(mean: float, se: float) -> str:
    return f"{mean:.3f}" if math.isnan(se) else f"{mean:.3f} ± {se:.3f}"


def _interval(bounds: tuple[float, float]) -> str:
    return f"[{bounds[0]:.3f}, {bounds[1]:.3f}]"


def _average(values: Any) -> str:
    present = [float(v) for v in values if isinstance(v, (int, float))]
    return f"{np.mean(present):.0f}" if present else ""


def _final(column: str):
    def value(run: Run) -> float | None:
        v = (record(run.result, "final") or {}).get(column)
        return float(v) if isinstance(v, (int, float)) else None
    return value


def _spanned(column: str, start: int):
    return lambda run: span_mean(run, column, start)


def _paired_cells(by_label: dict[str, list[Run]], columns: list[str], higher: bool,
                  reference: str, value: Any) -> dict[str, list[str]]:
    found = {c: paired_differences(by_label, value(c), higher, reference) for c in columns}
    rows: dict[str, list[str]] = {}
    for label in by_label:
        if all(label in found[c] for c in columns):
            rows[label] = [str(len(found[columns[0]][label].seeds))]
            for c in columns:
                d = found[c][label]
                signed = f"{d.mean:+.3f}" + ("" if math.isnan(d.se) else f" ± {d.se:.3f}")
                rows[label] += [signed, f"{d.ahead}/{len(d.seeds)}"]
    return rows


def paired(by_label: dict[str, list[Run]], columns: list[str], higher: bool,
           reference: str) -> list[str]:
    """Each label minus `reference` on the seeds both ran, at the final evaluation."""
    rows = _paired_cells(by_label, columns, higher, reference, _final)
    if not rows:
        return []
    header = ["method", "paired seeds"] + [x for c in columns
                                           for x in (f"{_short(c)} - {reference}", "ahead")]
    return [f"Paired by seed against {reference} (final evaluation): the method's value minus "
            f"{reference}'s on each seed both ran, mean ± s.e. over those seeds; ahead: the "
            f"seeds on which the method is better ({'higher' if higher else 'lower'} is "
            "better).", "",
            "| " + " | ".join(header) + " |", "|---" * len(header) + "|",
            *(f"| {label} | " + " | ".join(cells) + " |" for label, cells in rows.items()), ""]


def span(by_label: dict[str, list[Run]], columns: list[str], higher: bool, reference: str,
         start: int) -> list[str]:
    """Each run's mean of `columns` over its evaluations from `start` to its final one: per
    label mean ± s.e. over seeds, and paired against `reference`."""
    means: dict[str, list[str]] = {}
    for label, runs in by_label.items():
        cells = []
        for c in columns:
            values = [v for v in (span_mean(r, c, start) for r in runs) if v is not None]
            cells.append(_plain(*mean_se(values)) if values else "")
        if any(cells):
            means[label] = cells
    if not means:
        return []
    diffs = _paired_cells(by_label, columns, higher, reference,
                          lambda c: _spanned(c, start))
    header = ["method", *map(_short, columns)] + [
        x for c in columns for x in (f"{_short(c)} - {reference}, paired", "ahead")]
    lines = [f"Over the evaluations from iteration {start} to the final one (each run's mean "
             "of the metric over them, then mean ± s.e. over seeds; paired as above):", "",
             "| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    blank = ["", ""] * len(columns)
    for label, cells in means.items():
        extra = diffs[label][1:] if label in diffs else blank
        lines.append(f"| {label} | " + " | ".join(cells + extra) + " |")
    return lines + [""]


def steps(by_label: dict[str, list[Run]], split: str, higher: bool, unit: str) -> list[str]:
    """Steps each method needed to reach ERM's best seed-mean average (`steps_to_best`)."""
    key = f"{split}_mean"
    found = steps_to_best(by_label, key, higher)
    if found is None:
        return []
    lines = [f"Steps to {found.reference}'s best average (`{key}` averaged over seeds at each "
             f"evaluation; {found.reference} reaches {found.target:.3f} at "
             f"{found.reference_at:g} {unit}; resolution: the evaluation interval):", "",
             f"| method | seeds | first evaluation at or past it ({unit}) | "
             f"{found.reference}'s steps / these | paired by seed: reached {found.reference}'s "
             f"own best, {found.reference}'s steps / these (geometric mean, range) |",
             "|---|---|---|---|---|"]
    paired_found = paired_steps_to_best(by_label, key, higher, found.reference)
    for label in by_label:
        at, ratio = found.at[label], found.speedup(label)
        reached = f"{at:g}" if at is not None else f"not within {found.last[label]:g}"
        lines.append(f"| {label} | {len(by_label[label])} | {reached} | "
                     f"{'-' if ratio is None else f'x{ratio:.2f}'} | "
                     f"{_paired_steps_cell(paired_found.get(label))} |")
    fewer = [label for label, runs in by_label.items()
             if len(runs) < len(by_label[found.reference])]
    if fewer:  # a seed-mean over fewer seeds swings further: it passes a fixed target sooner
        lines += ["", f"{', '.join(fewer)}: fewer seeds than {found.reference}, so a noisier "
                  "seed-mean curve against the reference's; compare on equal seeds."]
    return lines + [""]


def _paired_steps_cell(found: PairedSteps | None) -> str:
    if found is None:
        return "-"
    cell = f"{found.reached} of {len(found.seeds)}"
    mean = found.geometric_mean()
    if mean is not None:
        cell += f", x{mean:.2f} (x{min(found.ratios):.2f}-x{max(found.ratios):.2f})"
    return cell


def risk_model_pcc(by_label: dict[str, list[Run]]) -> list[str]:
    """The risk model's Pearson correlation, from the `pearson` of each run's train records.

    Per run, the mean over its records (the whole run) and its last record (the model at the
    end); then mean ± s.e. over seeds. Methods without a risk model log none and are left out.
    """
    rows = []
    for label, runs in by_label.items():
        series = [[float(v) for _, v in s if isinstance(v, (int, float)) and math.isfinite(v)]
                  for s in run_series(runs, "pearson", "train")]
        series = [s for s in series if s]
        if series:
            cells = [_plain(*mean_se([np.mean(s) for s in series])),
                     _plain(*mean_se([s[-1] for s in series]))]
            rows.append(f"| {label} | {len(series)} | " + " | ".join(cells) + " |")
    if not rows:
        return []
    return ["Risk model's Pearson correlation of predicted and realised risk on each batch "
            "before it is trained on (`pearson` in the train records; per run the mean over "
            "its records, and its last record; mean ± s.e. over seeds):", "",
            "| method | seeds | over the run | last record |", "|---|---|---|---|",
            *rows, ""]


def timing(by_label: dict[str, list[Run]]) -> list[str]:
    """Mean per-run compute, from each result's `timing` entries ending in `_s`.

    No total: a benchmark may time parts inside other parts (a sampler inside training).
    """
    keys = sorted({k[:-2] for rs in by_label.values() for r in rs
                   for k, v in (r.result.get("timing") or {}).items()
                   if k.endswith("_s") and not k.endswith("per_s")  # rates are not times
                   and isinstance(v, (int, float))})
    if not keys:
        return []
    lines = ["Compute per run (mean over seeds; seconds, and ms per iteration where recorded; "
             "parts may contain one another):", "",
             "| method | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for label, runs in by_label.items():
        cells = []
        for key in keys:
            timings = [r.result.get("timing") or {} for r in runs]
            secs = [t[f"{key}_s"] for t in timings if isinstance(t.get(f"{key}_s"), (int, float))]
            per = [t.get(f"{key}_ms_per_iteration") for t in timings]
            cell = f"{np.mean(secs):.1f} s" if secs else ""
            if secs and None not in per:
                cell += f" ({np.mean(per):.2f} ms/it)"
            cells.append(cell)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines + [""]


def code(by_label: dict[str, list[Run]]) -> list[str]:
    """Which code each row's runs finished on (`result.json` provenance), so that a table mixing
    commits, uncommitted edits or library versions says so. Empty when no run records it."""
    if not any("provenance" in r.result for rs in by_label.values() for r in rs):
        return []
    lines = ["Code each run finished on (`provenance` in `result.json`; a resumed run records the "
             "code that finished it):", "", "| method | pdts commit (runs) | libraries | resumed |",
             "|---|---|---|---|"]
    for label, runs in by_label.items():
        commits: dict[str, int] = {}
        libraries: set[str] = set()
        for run in runs:
            info = run.result.get("provenance") or {}
            commit = info.get("commit")
            key = "not recorded" if not info else (
                (commit[:7] + (" (uncommitted edits)" if info.get("dirty") else ""))
                if commit else f"pdts {info.get('pdts', '?')} (no checkout)")
            commits[key] = commits.get(key, 0) + 1
            libs = info.get("libraries") or {}
            if libs:
                libraries.add(", ".join(f"{k} {v}" for k, v in sorted(libs.items())))
        shown = "; ".join(f"{k} ({n})" for k, n in commits.items())
        if len(commits) > 1:
            shown = f"**mixed**: {shown}"
        libs = next(iter(libraries)) if len(libraries) == 1 else (
            f"**{len(libraries)} sets**" if libraries else "")
        resumed = sum(1 for r in runs if int(r.result.get("resumes") or 0) > 0)
        starts = sorted({int(r.result["extensions"][0]["from"]) for r in runs
                         if r.result.get("extensions")})
        extended = sum(1 for r in runs if r.result.get("extensions"))
        note = (f" ({extended} extended, from budget {', '.join(map(str, starts))}: see "
                "`result.<budget>.json` for the code of the first part)" if extended else "")
        lines.append(f"| {label} | {shown} | {libs} | {resumed} of {len(runs)}{note} |")
    return lines + [""]
