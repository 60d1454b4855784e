import numpy as np
import pytest

from pdts.benchmarks.registry import get_benchmark
from pdts.errors import InputDataError
from pdts.landscapes import run_landscape
from pdts.landscapes.benchmark import LandscapesBenchmark, LandscapesConfig, LandscapesExperiment
from pdts.runs import RunDir


def test_registered_under_its_name_and_alias():
    assert isinstance(get_benchmark("landscapes"), LandscapesBenchmark)
    assert get_benchmark("landscapes-v0").name == "landscapes-v0"


def test_resolve_checks_family_and_sampler_settings():
    bench = LandscapesBenchmark()
    config = bench.resolve("pdts", 1, overrides={"family": "pool", "gamma": 2.0})
    assert config["family"] == "pool" and config["sampler"] == {"gamma": 2.0}
    with pytest.raises(InputDataError, match="family"):
        bench.resolve("erm", 0, overrides={"family": "nope"})
    with pytest.raises(InputDataError, match="iterations"):
        bench.resolve("erm", 0, overrides={"iterations": 0})
    with pytest.raises(InputDataError, match="alpha"):
        bench.resolve("drm", 0, overrides={"alpha": 2.0})


@pytest.mark.parametrize("method", ["erm", "drm"])
def test_a_benchmark_run_equals_run_landscape(method, tmp_path):
    bench = LandscapesBenchmark()
    config = bench.resolve(method, 3, overrides={"family": "cliff", "iterations": 12,
                                                 "eval_every": 5, "batch_size": 8})
    result = bench.run(config, RunDir(tmp_path / "run"))
    direct = run_landscape("cliff", method, budget=12, batch_size=8, seed=3)["final"]
    assert result["final"]["test_cvar0.9"] == pytest.approx(direct["cvar0.9"], rel=1e-12)
    assert result["final"]["test_mean"] == pytest.approx(direct["mean"], rel=1e-12)
    assert result["evaluations"] == direct["evaluations"]
    assert result["metadata"]["metric"] == {"name": "true risk", "higher_is_better": False,
                                            "split": "test"}
    counts = np.asarray(result["metadata"]["histogram"]["counts"])
    assert counts.sum() == 12 * 8  # every trained task (DRM: the worst half of 16) once


def test_experiment_state_round_trip_continues_identically():
    cfg = LandscapesConfig.from_dict({"method": "gdrm", "seed": 2, "family": "heavy_tailed",
                                      "iterations": 20, "batch_size": 8})
    first, second = LandscapesExperiment(cfg), LandscapesExperiment(cfg)
    first.train(7)
    second.load_state_dict(first.state_dict())
    first.train(20)
    second.train(20)
    np.testing.assert_array_equal(first.evaluate().per_task["test"],
                                  second.evaluate().per_task["test"])
    assert first.run.metrics()["picked_ratio"] == second.run.metrics()["picked_ratio"]


@pytest.mark.parametrize("family", ["pool_ids", "items"])
def test_indexed_families_run_on_the_runner(family, tmp_path):
    bench = LandscapesBenchmark()
    config = bench.resolve("erm", 0, overrides={"family": family, "iterations": 4,
                                                "batch_size": 8})
    result = bench.run(config, RunDir(tmp_path / "run"))
    histogram = result["metadata"]["histogram"]
    assert (histogram is None) == (family == "items")
    assert result["final_per_task"] and len(result["final_per_task"]) == (
        500 if family == "pool_ids" else 2000)
