"""`pdts report DIR`: aggregate finished runs into markdown tables and PNG plots."""

from pdts.report import write_report

__all__ = ["write_report"]
