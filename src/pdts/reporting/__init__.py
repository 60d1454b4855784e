"""`pdts report DIR`: aggregate finished runs into markdown tables and PNG plots.

Everything benchmark-specific (metric name and direction, budget unit, axis names, histogram
extent, OOD sweep) comes from the `metadata` block of each run's `result.json`.
"""

from pdts.reporting.load import ReportWarning, Run, load_runs
from pdts.reporting.report import write_report

__all__ = ["ReportWarning", "Run", "load_runs", "write_report"]
