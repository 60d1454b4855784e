"""Aggregate landscape run records over seeds: mean ± s.e. tables per family and a per-method
summary against ERM.

A record is one JSON line of `benchmarks/landscapes.py`: the run's identity (`family`, `label`,
`method`, `settings`, `mode`, `batch_size`, `seed`, `budget`) and its `metrics` at that budget
(the keys of `run_landscape(...)["final"]`).
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any, Iterable

import numpy as np

REFERENCE = "erm"
ROBUST = "drm"
METRICS = ("cvar0.9", "cvar0.5", "mean", "picked_ratio", "trained_ratio", "top10_hit", "pcc",
           "ms_per_iteration", "evaluations")


def mean_se(values: Iterable[float | None]) -> tuple[float, float, int]:
    """Mean, standard error (sample std / sqrt(n); NaN for n < 2) and n of the non-None values."""
    array = np.asarray([v for v in values if v is not None], dtype=np.float64)
    if array.size == 0:
        return math.nan, math.nan, 0
    se = float(array.std(ddof=1) / math.sqrt(array.size)) if array.size > 1 else math.nan
    return float(array.mean()), se, int(array.size)


def aggregate(records: Iterable[dict[str, Any]]) -> dict[tuple, dict[str, tuple[float, float, int]]]:
    """{(family, mode, batch_size, budget, label): {metric: (mean, se, n)}} over seeds."""
    groups: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for record in records:
        key = (record["family"], record["mode"], record["batch_size"], record["budget"],
               record["label"])
        groups[key].append(record["metrics"])
    return {key: {m: mean_se(r.get(m) for r in runs) for m in METRICS}
            for key, runs in groups.items()}


def relative_to_reference(stats: dict[tuple, dict[str, tuple[float, float, int]]], key: tuple,
                          metric: str = "cvar0.9") -> tuple[float, float] | None:
    """(100 * (method / ERM - 1), its s.e. in %) for the same family, mode, B and budget."""
    reference = stats.get(key[:4] + (REFERENCE,))
    if reference is None or key not in stats or key[4] == REFERENCE:
        return None
    m, se_m, _ = stats[key][metric]
    r, se_r, _ = reference[metric]
    if not r > 0:
        return None
    rel = 100.0 * (m / r - 1.0)
    # delta method for a ratio of independent means
    se = 100.0 * (m / r) * math.sqrt((se_m / m) ** 2 + (se_r / r) ** 2) if m > 0 else math.nan
    return rel, se


def _fmt(value: float | None, digits: int = 3) -> str:
    return "—" if value is None or math.isnan(value) else f"{value:.{digits}g}"


def _pm(stat: tuple[float, float, int]) -> str:
    mean, se, _ = stat
    return _fmt(mean) if math.isnan(se) else f"{_fmt(mean)} ± {_fmt(se, 2)}"


def family_table(stats: dict[tuple, dict[str, tuple[float, float, int]]], family: str,
                 labels: list[str], *, mode: str, batch_size: int,
                 budgets: list[int]) -> str:
    """Markdown table of one family: a row per (budget, label)."""
    lines = [
        "| budget | method | CVaR_0.9 | vs ERM | CVaR_0.5 | mean | picked | trained | top-10% "
        "| PCC | ms/it | evals/upd | seeds |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for budget in budgets:
        for label in labels:
            key = (family, mode, batch_size, budget, label)
            if key not in stats:
                continue
            s = stats[key]
            rel = relative_to_reference(stats, key)
            rel_text = "—" if rel is None else (
                f"{rel[0]:+.1f}%" if math.isnan(rel[1]) else f"{rel[0]:+.1f} ± {rel[1]:.1f}%")
            lines.append(
                f"| {budget} | {label} | {_pm(s['cvar0.9'])} | {rel_text} | "
                f"{_fmt(s['cvar0.5'][0])} | {_fmt(s['mean'][0])} | {_fmt(s['picked_ratio'][0])} | "
                f"{_fmt(s['trained_ratio'][0])} | {_fmt(s['top10_hit'][0])} | "
                f"{_fmt(s['pcc'][0], 2)} | {_fmt(s['ms_per_iteration'][0], 2)} | "
                f"{_fmt(s['evaluations'][0] / budget, 3)} | {s['cvar0.9'][2]} |"
            )
    return "\n".join(lines)


def summary_lines(stats: dict[tuple, dict[str, tuple[float, float, int]]], families: list[str],
                  labels: list[str], *, mode: str, batch_size: int,
                  budgets: list[int]) -> list[str]:
    """Per label and budget: on how many families it beats ERM's final CVaR_0.9, and by how much."""
    lines = []
    for label in labels:
        if label == REFERENCE:
            continue
        for budget in budgets:
            rels = []
            for family in families:
                rel = relative_to_reference(stats, (family, mode, batch_size, budget, label))
                if rel is not None:
                    rels.append((family, *rel))
            if not rels:
                continue
            beats = sum(r < 0 for _, r, _ in rels)
            clear = sum(r < 0 and not math.isnan(se) and r < -2 * se for _, r, se in rels)
            worse = sum(r > 0 and not math.isnan(se) and r > 2 * se for _, r, se in rels)
            mean_rel = float(np.mean([r for _, r, _ in rels]))
            worst = max(rels, key=lambda item: item[1])
            best = min(rels, key=lambda item: item[1])
            line = (f"- **{label}** @ {budget}: beats ERM on {beats}/{len(rels)} families "
                    f"({clear} by > 2 s.e.; {worse} worse by > 2 s.e.); mean {mean_rel:+.1f}% "
                    f"vs ERM; best {best[1]:+.1f}% ({best[0]}), worst {worst[1]:+.1f}% "
                    f"({worst[0]})")
            # DRM pays twice the evaluations: the bar a model-based sampler should still clear
            pairs = [(stats[(f, mode, batch_size, budget, label)]["cvar0.9"][0],
                      stats[(f, mode, batch_size, budget, ROBUST)]["cvar0.9"][0])
                     for f, _, _ in rels if (f, mode, batch_size, budget, ROBUST) in stats]
            if label != ROBUST and pairs:
                line += f"; beats DRM on {sum(a < b for a, b in pairs)}/{len(pairs)}"
            lines.append(line)
    return lines
