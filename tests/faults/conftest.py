"""The uninterrupted runs every fault test compares against (computed once per session)."""

from __future__ import annotations

import pytest
from faultkit import OVERRIDES

from pdts.grid import SerialBackend, build_grid, run_grid


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """erm, seeds 0 and 1, run start to end on the serial backend in this process."""
    out = tmp_path_factory.mktemp("reference")
    specs = build_grid("sinusoid", ["erm"], [0, 1], out, overrides=OVERRIDES)
    summaries = run_grid(specs, SerialBackend(), show_progress=False)
    assert [s["status"] for s in summaries] == ["finished", "finished"], summaries
    return out
