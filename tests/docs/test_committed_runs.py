"""The run trees committed under docs/results/runs/ (what the results pages were reported from)
must stay readable by today's report code, so the pages can be re-reported without re-running."""

import warnings
from pathlib import Path

import pytest

from pdts.reporting import write_report
from pdts.reporting.load import ReportWarning, load_runs, pending

ROOT = Path(__file__).resolve().parents[2] / "docs" / "results" / "runs"
TREES = sorted(p for p in ROOT.iterdir() if p.is_dir()) if ROOT.is_dir() else []


@pytest.mark.parametrize("tree", TREES, ids=[t.name for t in TREES])
def test_committed_run_tree_reports_without_warnings(tree, tmp_path):
    runs = load_runs(tree)
    assert runs and not pending(tree)  # only finished runs are exported
    for run in runs:
        assert run.metrics and "final" in run.result and not (run.path / "checkpoint.pt").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReportWarning)
        paths = write_report(tree, out=tmp_path, plots=False)
    table = Path(paths["markdown"]).read_text()
    for label in {run.label for run in runs}:
        assert f"| {label} |" in table or f"| **{label}** |" in table
