import pytest

pytest.importorskip("matplotlib")

from pdts.landscapes import get_family, run_landscape  # noqa: E402
from pdts.landscapes.plots import plot_family  # noqa: E402


@pytest.mark.parametrize("name", ["two_regions", "sparse_8d", "pool"])
def test_plot_family_writes_a_png(name, tmp_path):
    runs = {}
    for method in ("erm", "drm"):
        r = run_landscape(name, method, budget=3, batch_size=8, seed=0, record_picks=True)
        runs[method] = (r["picks"], r["pick_weights"])
    path = plot_family(get_family(name), runs, tmp_path / "sub" / f"{name}.png", budget=3)
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_of_bare_ids(tmp_path):
    r = run_landscape("items", "erm", budget=3, batch_size=8, seed=0, record_picks=True)
    path = plot_family(get_family("items"), {"erm": (r["picks"], r["pick_weights"])},
                       tmp_path / "items.png")
    assert path.exists()
