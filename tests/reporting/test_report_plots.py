from pathlib import Path

import pytest

from pdts.reporting import load_runs
from pdts.reporting.aggregate import group_runs

from synthetic_runs import loss_runs, old_runs, return_runs, sweep_runs

pytest.importorskip("matplotlib")

from pdts.reporting import plots  # noqa: E402  (needs matplotlib)


def _groups(root: Path, *writers):
    for write in writers:
        write(root)
    return group_runs(load_runs(root))


def _png(path: str) -> bool:
    return Path(path).read_bytes()[:4] == b"\x89PNG"


def test_loss_benchmark_figures(tmp_path):
    groups = _groups(tmp_path, loss_runs)
    paths = plots.plot_benchmark("toy-loss", groups["toy-loss"], tmp_path / "out")
    assert set(paths) == {"toy-loss_curves", "toy-loss_cvar_alpha", "toy-loss_task_histogram",
                          "toy-loss_pearson"}
    assert all(_png(p) for p in paths.values())


def test_histogram_has_a_colour_bar_and_metadata_axes(tmp_path):
    plt = plots._pyplot()
    groups = _groups(tmp_path, loss_runs)
    runs = groups["toy-loss"]
    fig = plots._histograms(plt, "toy-loss", runs, runs["erm"][0].meta)
    panels, bar = fig.axes[:2], fig.axes[2]
    assert len(fig.axes) == 3 and bar.get_ylabel() == "fraction of trained-on tasks"
    assert panels[0].get_xlabel() == "amplitude" and panels[0].get_ylabel() == "phase"
    image = panels[1].get_images()[0]
    assert image.get_extent() == [0.0, 5.0, 0.0, 3.0]
    # pdts puts its 15 trained-on tasks in 3 cells: 1/3 each, and the colour scale is shared
    assert image.get_array().max() == pytest.approx(1 / 3) and image.get_clim() == (0, 1 / 3)
    plt.close(fig)


def test_return_benchmark_has_ood_and_no_pearson(tmp_path):
    groups = _groups(tmp_path, return_runs)
    paths = plots.plot_benchmark("toy-return", groups["toy-return"], tmp_path)
    assert set(paths) == {"toy-return_curves", "toy-return_cvar_alpha", "toy-return_ood"}
    plt = plots._pyplot()
    runs = groups["toy-return"]
    meta = runs["erm"][0].meta
    fig = plots._ood(plt, "toy-return", runs, meta)
    assert fig.axes[0].get_xlabel() == "engine power"
    assert fig.axes[0].get_ylabel() == "validation return"
    plt.close(fig)
    fig = plots._curves(plt, "toy-return", runs, meta, ["val_mean", "val_cvar0.9"])
    assert [ax.get_xlabel() for ax in fig.axes] == ["env steps", "env steps"]
    assert fig.axes[0].get_yscale() == "linear"  # returns are not drawn on a log scale
    plt.close(fig)


def test_sweep_grid_gets_a_metric_against_value_plot(tmp_path):
    groups = _groups(tmp_path, sweep_runs)
    paths = plots.plot_benchmark("toy-loss", groups["toy-loss"], tmp_path)
    assert _png(paths["toy-loss_sweep_gamma"])
    plt = plots._pyplot()
    runs = groups["toy-loss"]
    series = {"pdts": [(0.5, "pdts__gamma=0.5"), (2.0, "pdts__gamma=2"),
                       (10.0, "pdts__gamma=10")]}
    fig = plots._sweep(plt, "toy-loss", runs, runs["pdts__gamma=2"][0].meta, ["test_mean"],
                       "gamma", series)
    x, y = fig.axes[0].lines[0].get_data()
    assert list(x) == [0.5, 2.0, 10.0] and list(y) == [2.0, 3.5, 11.5]  # 1 + gamma + mean seed
    assert fig.axes[0].get_xscale() == "log"  # values span more than a factor 10
    plt.close(fig)


def test_old_runs_plot_with_generic_labels(tmp_path):
    groups = _groups(tmp_path, old_runs)
    paths = plots.plot_benchmark("old-bench", groups["old-bench"], tmp_path)
    assert {"old-bench_curves", "old-bench_cvar_alpha", "old-bench_task_histogram"} <= set(paths)
    plt = plots._pyplot()
    fig = plots._histograms(plt, "old-bench", groups["old-bench"],
                            groups["old-bench"]["erm"][0].meta)
    assert fig.axes[0].get_xlabel() == "task dimension 0 (bin)"
    plt.close(fig)
