"""Numbers over seeds: mean ± standard error, bootstrap intervals, the IQM, learning curves.

Runs are grouped by (benchmark, label). A table cell is the mean over seeds ± the standard error
(sample std / sqrt(n)), plus percentile confidence intervals from a stratified bootstrap of the
mean and of the interquartile mean (IQM, the mean of the middle 50%), the estimators that rliable
(Agarwal et al., 2021, "Deep RL at the edge of the statistical precipice") recommends for few
seeds. Every interval is seeded, so a report is reproducible.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from dataclasses import dataclass
from typing import Any, Callable, Iterator

import numpy as np

from pdts.errors import MissingDependencyError
from pdts.reporting.load import Run, warn
from pdts.reporting.schema import record
from pdts.seeding import numpy_rng, seed_sequence

RESAMPLES = 2000
CONFIDENCE = 0.95
BOOTSTRAP_SEED = 0

Groups = dict[str, dict[str, list[Run]]]  # benchmark -> label -> runs (one per seed)


def mean_se(values: Any) -> tuple[float, float]:
    """Mean and standard error of the mean; the error is NaN for a single value."""
    array = np.asarray(values, dtype=float)
    se = float(array.std(ddof=1) / math.sqrt(array.size)) if array.size > 1 else float("nan")
    return float(array.mean()), se


def iqm(values: Any, axis: int = -1) -> Any:
    """Interquartile mean: drop `floor(n / 4)` values at each end, average the rest."""
    ordered = np.sort(np.asarray(values, dtype=float), axis=axis)
    n = ordered.shape[axis]
    cut = n // 4
    return np.take(ordered, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


def stratified_bootstrap_ci(scores: Any, statistic: Callable[..., Any], *,
                            resamples: int = RESAMPLES, confidence: float = CONFIDENCE,
                            seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile interval of `statistic` over bootstrap resamples of `scores`.

    Args:
        scores: `runs x strata` (a 1-d array is one stratum). Each resample redraws, with
            replacement, the runs of every stratum separately, then applies `statistic` to all
            redrawn values together, so every stratum keeps its weight (rliable's
            `StratifiedBootstrap`).
        statistic: maps an `resamples x values` array to one value per row (`axis=-1`).

    Returns:
        (low, high); NaNs when there are fewer than two runs.
    """
    matrix = np.asarray(scores, dtype=float)
    if matrix.ndim == 1:
        matrix = matrix[:, None]
    runs, strata = matrix.shape
    if runs < 2:
        return float("nan"), float("nan")
    rng = numpy_rng(seed_sequence(seed))
    rows = rng.integers(0, runs, size=(resamples, runs, strata))
    drawn = np.take_along_axis(matrix[None], rows, axis=1).reshape(resamples, runs * strata)
    stats = statistic(drawn, axis=-1)
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(stats, [tail, 100 - tail])
    return float(low), float(high)


@dataclass(frozen=True)
class Cell:
    """One metric of one group: n seeds, mean ± s.e., and the bootstrap intervals."""

    n: int
    mean: float
    se: float
    ci: tuple[float, float]
    iqm: float
    iqm_ci: tuple[float, float]


def summarise(values: Any, *, resamples: int = RESAMPLES, confidence: float = CONFIDENCE,
              seed: int = BOOTSTRAP_SEED) -> Cell:
    array = np.asarray(values, dtype=float)
    mean, se = mean_se(array)
    options = dict(resamples=resamples, confidence=confidence, seed=seed)
    return Cell(array.size, mean, se, stratified_bootstrap_ci(array, np.mean, **options),
                float(iqm(array)), stratified_bootstrap_ci(array, iqm, **options))


def natural_key(label: str) -> tuple:
    """Natural order of labels: `pdts__gamma=2` before `pdts__gamma=10`."""
    parts = []
    for part in label.split("__"):
        key, _, value = part.partition("=")
        try:
            parts.append((key, 0, float(value), ""))
        except ValueError:
            parts.append((key, 1, 0.0, value))
    return tuple(parts)


def group_runs(runs: list[Run]) -> Groups:
    grouped: Groups = defaultdict(lambda: defaultdict(list))
    for run in sorted(runs, key=lambda r: (r.benchmark, natural_key(r.label), r.path)):
        grouped[run.benchmark][run.label].append(run)
    return {bench: dict(by_label) for bench, by_label in grouped.items()}


def _alpha(column: str) -> float:
    return float(column.rsplit("cvar", 1)[1])


def metric_columns(runs: list[Run], source: str = "final") -> list[str]:
    """`<split>_mean`, every `<split>_cvar<alpha>` and `<split>_success` (the fraction of
    successful episodes, where a benchmark defines success) that all runs' `source` records
    share."""
    split = runs[0].meta.metric.split
    pattern = re.compile(rf"{re.escape(split)}_(mean|success|cvar\d*\.?\d+)$")
    keys = [{k for k in (record(r.result, source) or {}) if pattern.match(k)} for r in runs]
    shared = set.intersection(*keys) if keys else set()
    if shared != set.union(*keys):
        warn(f"runs of {runs[0].benchmark} logged different metrics in their {source} "
             f"evaluation; only the shared ones are tabled: {sorted(shared)}")
    cvars = sorted((k for k in shared if "cvar" in k), key=_alpha)
    return ([f"{split}_mean"] if f"{split}_mean" in shared else []) + cvars + (
        [f"{split}_success"] if f"{split}_success" in shared else [])


def headline(columns: list[str]) -> list[str]:
    """The columns worth a figure: the mean and the worst tail (the largest alpha's CVaR)."""
    means = [c for c in columns if c.endswith("_mean")]
    cvars = [c for c in columns if "cvar" in c]
    return means[:1] + ([max(cvars, key=_alpha)] if cvars else [])


def table(by_label: dict[str, list[Run]], source: str, columns: list[str],
          **bootstrap: Any) -> dict[str, dict[str, Cell]]:
    """label -> column -> Cell, over the runs of each label that have a `source` record."""
    cells: dict[str, dict[str, Cell]] = {}
    for label, runs in by_label.items():
        records = [rec for rec in (record(r.result, source) for r in runs) if rec]
        if records:
            cells[label] = {c: summarise([rec[c] for rec in records], **bootstrap)
                            for c in columns}
    return cells


def frame(runs: list[Run], source: str = "final") -> Any:
    """A tidy pandas DataFrame: one row per run, its identity and every numeric metric."""
    try:
        import pandas as pd
    except ImportError as exc:
        raise MissingDependencyError("`frame` needs pandas: pip install pandas") from exc
    rows = []
    for run in runs:
        metrics = record(run.result, source) or {}
        rows.append({"benchmark": run.benchmark, "label": run.label, "method": run.method,
                     "seed": run.result.get("seed"), "path": str(run.path),
                     "evaluations": run.result.get("evaluations"),
                     "budget": run.result.get("budget"),
                     **{k: v for k, v in metrics.items()
                        if isinstance(v, (int, float)) and not isinstance(v, bool)}})
    return pd.DataFrame(rows)


def sweeps(labels: list[str]) -> dict[str, dict[str, list[tuple[float, str]]]]:
    """Grid labels `method__key=value[__key2=value2]` as {key: {series: [(value, label)]}}.

    A series is the label without `key`'s part, so a two-key grid gives one line per value of
    the other key. Keys with fewer than two numeric values are not sweeps.
    """
    found: dict[str, dict[str, list[tuple[float, str]]]] = defaultdict(lambda: defaultdict(list))
    for label in labels:
        parts = label.split("__")
        for i, part in enumerate(parts[1:], start=1):
            key, sep, value = part.partition("=")
            try:
                number = float(value)
            except ValueError:
                continue
            if sep:
                found[key]["__".join(parts[:i] + parts[i + 1:])].append((number, label))
    return {key: {s: sorted(points) for s, points in series.items()}
            for key, series in found.items()
            if len({v for points in series.values() for v, _ in points}) > 1}


@dataclass(frozen=True)
class Curve:
    x: np.ndarray
    mean: np.ndarray
    se: np.ndarray

    def __len__(self) -> int:
        return int(self.x.size)


def run_series(runs: list[Run], key: str, kind: str) -> list[list[tuple[float, float]]]:
    """Per run with any, its (iteration, value) pairs of `key` in its `kind` records."""
    return [s for s in ([(r["iteration"], r[key]) for r in run.metrics
                         if r.get("kind") == kind and key in r and "iteration" in r]
                        for run in runs) if s]


def curve(runs: list[Run], key: str, kind: str = "eval") -> Curve:
    """Mean and s.e. over runs of `key` in their `kind` records.

    Evaluations are aligned by order, at the runs' mean k-th iteration: RL evaluations fire at
    the first step past each schedule point, which differs slightly between runs. Diagnostics
    ("train" records) that runs log at different steps are averaged in common bins instead.
    Runs without records of `key` are left out (load warned about them).
    """
    series = run_series(runs, key, kind)
    if kind == "train" and len({tuple(i for i, _ in s) for s in series}) > 1:
        return binned_curve(series)
    n = min((len(s) for s in series), default=0)
    if n == 0:
        return Curve(np.array([]), np.array([]), np.array([]))
    x = np.array([[s[i][0] for i in range(n)] for s in series], dtype=float).mean(0)
    values = np.array([[s[i][1] for i in range(n)] for s in series], dtype=float)
    se = values.std(0, ddof=1) / math.sqrt(len(series)) if len(series) > 1 else np.zeros(n)
    return Curve(x, values.mean(0), se)


@dataclass(frozen=True)
class StepsToBest:
    """When each label's seed-mean curve first reaches the reference label's best value."""

    reference: str
    target: float  # the reference's best seed-mean value
    reference_at: float  # the step of the reference's first evaluation at that value
    at: dict[str, float | None]  # label -> first evaluation at or past `target` (None: never)
    last: dict[str, float]  # label -> its last evaluation step

    def speedup(self, label: str) -> float | None:
        """`reference_at / at`: how many times fewer steps `label` needed (None: not reached,
        or reached at the first evaluation, step 0)."""
        at = self.at[label]
        return None if at is None or at <= 0 else self.reference_at / at


def steps_to_best(by_label: dict[str, list[Run]], key: str, higher_is_better: bool,
                  reference: str = "erm") -> StepsToBest | None:
    """The paper's "fewer steps to ERM's best average return" (Sec. 5.3), on evaluation curves.

    The reference's best value is taken on its seed-mean curve of `key` (each evaluation point
    averaged over seeds, as `curve` aligns them); every label's step is the first point of its
    own seed-mean curve at or past that value, so the resolution is the evaluation interval.
    None when the reference label is absent or has fewer than two evaluations.
    """
    if reference not in by_label:
        return None
    curves = {label: curve(runs, key) for label, runs in by_label.items()}
    ref = curves[reference]
    if len(ref) < 2:
        return None
    best = int(np.argmax(ref.mean) if higher_is_better else np.argmin(ref.mean))
    target = float(ref.mean[best])
    at: dict[str, float | None] = {}
    for label, c in curves.items():
        reached = np.flatnonzero(c.mean >= target if higher_is_better else c.mean <= target)
        at[label] = float(c.x[reached[0]]) if reached.size else None
    return StepsToBest(reference, target, float(ref.x[best]), at,
                       {label: float(c.x[-1]) if len(c) else math.nan
                        for label, c in curves.items()})


@dataclass(frozen=True)
class PairedSteps:
    """Per seed both labels ran, the reference run's own best value and when this label's run
    of the same seed first reached it."""

    seeds: tuple[int, ...]  # seeds both ran
    reached: int  # of those, where this label's run reached the reference run's best
    ratios: tuple[float, ...]  # reference's step / this label's, where both are past step 0

    def geometric_mean(self) -> float | None:
        """Typical speed-up: the ratios are multiplicative, so their geometric mean."""
        return float(np.exp(np.mean(np.log(self.ratios)))) if self.ratios else None


def _seeded_series(runs: list[Run], key: str) -> Iterator[tuple[int, list[tuple[float, float]]]]:
    """(seed, evaluation series of `key`) of each run with an integer seed and such records."""
    for run in runs:
        seed = run.result.get("seed")
        series = run_series([run], key, "eval")
        if isinstance(seed, int) and series:
            yield seed, series[0]


def _first_at(series: list[tuple[float, float]], target: float, higher: bool) -> float | None:
    for step, value in series:
        if (value >= target) if higher else (value <= target):
            return float(step)
    return None


def paired_steps_to_best(by_label: dict[str, list[Run]], key: str, higher_is_better: bool,
                         reference: str = "erm") -> dict[str, PairedSteps]:
    """`steps_to_best` seed by seed: each reference run's best value of `key` on its own curve,
    and the first evaluation at which the same seed's run of each label reaches it.

    The seed-mean version compares mean curves, so one seed that jumps early moves every label's
    step; pairing asks, on each seed, whether this label got where the reference got, and how
    much sooner. Labels sharing no seed with `reference` are left out; so is `reference`.
    """
    if reference not in by_label:
        return {}
    best: dict[int, tuple[float, float]] = {}  # seed -> (best value, first step at it)
    for seed, series in _seeded_series(by_label[reference], key):
        if len(series) >= 2:
            values = [v for _, v in series]
            i = int(np.argmax(values) if higher_is_better else np.argmin(values))
            best[seed] = (float(values[i]), float(series[i][0]))
    found: dict[str, PairedSteps] = {}
    for label, runs in by_label.items():
        if label == reference:
            continue
        seeds, reached, ratios = [], 0, []
        for seed, series in _seeded_series(runs, key):
            if seed not in best:
                continue
            seeds.append(seed)
            target, ref_at = best[seed]
            at = _first_at(series, target, higher_is_better)
            if at is not None:
                reached += 1
                if at > 0 and ref_at > 0:
                    ratios.append(ref_at / at)
        if seeds:
            found[label] = PairedSteps(tuple(sorted(seeds)), reached, tuple(ratios))
    return found


def binned_curve(series: list[list[tuple[float, float]]], bins: int = 20) -> Curve:
    """Per-run means in `bins` equal bins up to the last step, then mean and s.e. over the runs
    that logged in each bin (s.e. 0 where only one did); empty bins are left out."""
    top = max(s[-1][0] for s in series)
    edges = np.linspace(0, top, bins + 1)
    table_ = np.full((len(series), bins), np.nan)
    for row, s in zip(table_, series):
        steps = np.array([i for i, _ in s], dtype=float)
        values = np.array([v for _, v in s], dtype=float)
        which = np.clip(np.searchsorted(edges, steps, side="right") - 1, 0, bins - 1)
        for b in np.unique(which):
            row[b] = values[which == b].mean()
    keep = np.any(~np.isnan(table_), axis=0)
    means, errors = [], []
    for column in table_[:, keep].T:
        mean, se = mean_se(column[~np.isnan(column)])
        means.append(mean)
        errors.append(0.0 if math.isnan(se) else se)
    return Curve(0.5 * (edges[:-1] + edges[1:])[keep], np.array(means), np.array(errors))


@dataclass(frozen=True)
class Paired:
    """`label - reference` on the seeds both ran, in the metric's units."""

    seeds: tuple[int, ...]
    mean: float  # mean over those seeds of the per-seed difference
    se: float  # its standard error (NaN for one seed)
    ahead: int  # seeds on which `label` is better, in the metric's direction


def paired_differences(by_label: dict[str, list[Run]], value: Callable[[Run], float | None],
                       higher_is_better: bool, reference: str = "erm") -> dict[str, Paired]:
    """Per label, `value(run) - value(reference's run)` on each seed both labels ran.

    Pairing by seed removes what two methods' runs of one seed share (the validation tasks,
    the initial networks, the environment's noise streams), so the difference is measured with
    less noise than the difference of two means. Labels sharing no seed with `reference`, and
    runs for which `value` is None, are left out; so is `reference` itself.
    """
    if reference not in by_label:
        return {}
    base = {int(r.result["seed"]): value(r) for r in by_label[reference]
            if isinstance(r.result.get("seed"), int)}
    found: dict[str, Paired] = {}
    for label, runs in by_label.items():
        if label == reference:
            continue
        pairs = {}
        for run in runs:
            seed = run.result.get("seed")
            mine = value(run) if isinstance(seed, int) else None
            if mine is not None and base.get(seed) is not None:
                pairs[seed] = mine - base[seed]
        if pairs:
            seeds = tuple(sorted(pairs))
            diff = np.array([pairs[s] for s in seeds])
            mean, se = mean_se(diff)
            ahead = int((diff > 0).sum() if higher_is_better else (diff < 0).sum())
            found[label] = Paired(seeds, mean, se, ahead)
    return found


def check_groups(groups: Groups) -> None:
    """Warn where one group's runs are not comparable point by point."""
    for bench, by_label in groups.items():
        directions = {r.meta.metric.higher_is_better for rs in by_label.values() for r in rs}
        if len(directions) > 1:
            warn(f"runs of {bench} disagree on whether higher is better; the first "
                 "run's direction is used for bold and CVaR")
        for label, runs in by_label.items():
            problem = _schedule_mismatch(runs)
            if problem:
                warn(f"{bench} / {label}: runs logged different evaluation points "
                     f"({problem}); curves are aligned by evaluation order and cut to "
                     "the shortest run")


def _schedule_mismatch(runs: list[Run]) -> str | None:
    windows = [w for w in map(_eval_windows, runs) if w[0].size]
    if len(windows) < 2:
        return None
    counts = sorted({w[0].size for w in windows})
    if len(counts) > 1:
        return f"{counts[0]} to {counts[-1]} evaluations"
    # An evaluation runs at the first iteration boundary at or past its schedule point, so it
    # stands for any point after the run's previous record up to its own iteration (an RL
    # iteration is a batch of episodes: DRM's lag by up to a fifth of a 5e4-step spacing). The
    # runs share a schedule where, at every evaluation, those windows overlap.
    ends = np.array([w[0] for w in windows])
    starts = np.array([w[1] for w in windows])
    apart = starts.max(0) >= ends.min(0)
    if np.any(apart):
        k = int(np.argmax(apart))
        return f"evaluation {k + 1} at iteration {ends[:, k].min():g} to {ends[:, k].max():g}"
    return None


def _eval_windows(run: Run) -> tuple[np.ndarray, np.ndarray]:
    """(iteration of each evaluation, iteration of the run's last other record before it, or
    -inf if none). A run with no other records does not show its boundaries: its evaluations
    are taken to fire up to a tenth of their spacing past the point (at least half an
    iteration, so that identical schedules always overlap)."""
    evals = np.array([r["iteration"] for r in run.metrics
                      if r.get("kind") == "eval" and "iteration" in r], dtype=float)
    marks = np.unique([float(r["iteration"]) for r in run.metrics
                       if r.get("kind") != "eval" and "iteration" in r])
    if not marks.size:
        spacing = np.diff(evals)
        lag = max(0.1 * float(spacing.min()), 0.5) if spacing.size else 0.5
        return evals, evals - lag
    before = np.searchsorted(marks, evals) - 1  # the last record strictly before each one
    starts = np.where(before >= 0, marks[np.maximum(before, 0)], -np.inf)
    return evals, starts
