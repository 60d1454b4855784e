"""What every benchmark shares: presets, checked configs, method fallback, `settings`."""

from __future__ import annotations

import pytest

from pdts.benchmarks.registry import get_benchmark, register_benchmark
from pdts.benchmarks.sinusoid import SinusoidBenchmark, SinusoidExperiment
from pdts.benchmarks.sinusoid_tasks import SINUSOID_SPACE
from pdts.cli import main
from pdts.errors import InputDataError, UnknownNameError
from pdts.samplers import PDTS, available_samplers, make_sampler
from pdts.samplers.registry import SAMPLERS

TINY = ["iterations=6", "eval_every=3", "log_every=3", "test_tasks=10", "validation_tasks=5",
        "eval_points=20"]


@pytest.mark.parametrize("item", [
    "iterations=abc", "iterations=0", "iterations=-5", "iterations=1.5", "iterations=true",
    "batch_size=0", "eval_every=0", "log_every=0", "gamma=-1", "hidden=5", "outer_lr=-1",
])
def test_bad_values_are_one_line_naming_key_and_value_and_nothing_is_written(
        item, tmp_path, capsys):
    key, _, value = item.partition("=")
    argv = ["run", "sinusoid", "--method", "pdts", "--out", str(tmp_path), "--quiet",
            "--set", item]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pdts: error:") and err.count("\n") == 1
    shown = {"true": "True"}.get(value, value)
    assert f"`{key}`" in err and f"got {shown}" in err.replace("'", "")
    assert not any(tmp_path.iterdir())


def test_resolve_raises_input_data_error_for_bad_values():
    bench = get_benchmark("sinusoid")
    with pytest.raises(InputDataError, match="`iterations`"):
        bench.resolve("erm", 0, overrides={"iterations": 0})
    with pytest.raises(UnknownNameError, match="preset"):
        bench.resolve("erm", 0, preset="papr")
    with pytest.raises(InputDataError, match="`seed`"):
        bench.resolve("erm", -1)


def test_a_whole_section_is_not_an_override_and_the_error_says_how_to_set_it():
    bench = get_benchmark("sinusoid")
    with pytest.raises(InputDataError, match=r"`sampler` names a config section.*sampler\.KEY"):
        bench.resolve("pdts", 0, overrides={"sampler": {"gamma": 1.0}})
    config = bench.resolve("pdts", 0, overrides={"sampler.gamma": 1.0})
    assert config["sampler"]["gamma"] == 1.0


@pytest.mark.parametrize("key", ["sampler.risk_model_settings.fit_steps",
                                 "risk_model_settings.fit_steps"])
def test_a_sampler_setting_s_sub_setting_is_set_key_by_key(key):
    bench = get_benchmark("sinusoid")
    config = bench.resolve("pdts", 0, overrides={key: 10, "risk_model_settings.num_features": 96})
    assert config["sampler"]["risk_model_settings"] == {"fit_steps": 10, "num_features": 96}


def test_a_bad_sub_setting_is_named_by_the_model_before_anything_is_written(tmp_path, capsys):
    argv = ["run", "sinusoid", "--method", "pdts", "--out", str(tmp_path), "--quiet",
            "--set", "risk_model_settings.fit_stpes=10"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "fit_stpes" in err and "fit_steps" in err  # the bad key and the allowed ones
    assert not any(tmp_path.iterdir())


class PoolOf8(PDTS):
    """PDTS with a different library default, as if the library's defaults had moved."""

    name = "pdts"

    def __init__(self, space, batch_size, *, seed=None, pool_ratio: float = 8.0, **options):
        super().__init__(space, batch_size, seed=seed, pool_ratio=pool_ratio, **options)


def test_default_preset_follows_library_defaults_and_paper_methods_the_authors(monkeypatch):
    monkeypatch.setitem(SAMPLERS, "pdts", PoolOf8)
    bench = SinusoidBenchmark()
    default = bench.config_class.from_dict(bench.resolve("pdts", 0))
    authors = bench.config_class.from_dict(bench.resolve("pdts", 0, preset="paper-methods"))
    assert SinusoidExperiment(default).sampler.pool_size == 8 * default.batch_size
    assert SinusoidExperiment(authors).sampler.pool_size == 512


class Variant(PDTS):
    name = "pdts-variant"


def test_a_method_without_a_table_entry_runs_on_its_own_defaults(monkeypatch, tmp_path):
    monkeypatch.setitem(SAMPLERS, Variant.name, Variant)
    assert Variant.name in available_samplers()
    bench = SinusoidBenchmark()
    own = make_sampler(Variant.name, SINUSOID_SPACE, batch_size=16, seed=0)
    for preset in bench.presets:
        config = bench.config_class.from_dict(bench.resolve(Variant.name, 0, preset=preset))
        assert SinusoidExperiment(config).sampler.pool_size == own.pool_size
    argv = ["run", "sinusoid", "--method", Variant.name, "--out", str(tmp_path), "--quiet"]
    for item in TINY:
        argv += ["--set", item]
    assert main(argv) == 0


@pytest.mark.parametrize("method", ["erm", "pdts"])
def test_settings_list_every_override_with_a_default_that_resolves(method):
    bench = get_benchmark("sinusoid")
    rows = bench.settings(method)
    assert all(set(r) == {"name", "type", "default", "help"} and r["help"] for r in rows)
    names = [r["name"] for r in rows]
    assert "iterations" in names and "method" not in names and "sampler" not in names
    base = bench.resolve(method, 0)
    for row in rows:
        resolved = bench.resolve(method, 0, overrides={row["name"]: row["default"]})
        if row["name"] in base:
            assert resolved == base


def test_register_benchmark_accepts_a_class_or_a_path():
    class Renamed(SinusoidBenchmark):
        name = "sinusoid-copy-v0"

    register_benchmark(Renamed.name, Renamed, alias="sinusoid-copy")
    assert get_benchmark("sinusoid-copy").name == Renamed.name
    register_benchmark("sinusoid-path-v0", "pdts.benchmarks.sinusoid:SinusoidBenchmark")
    assert isinstance(get_benchmark("sinusoid-path-v0"), SinusoidBenchmark)
