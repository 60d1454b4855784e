"""Grid planning: every spec validated and every folder claimed once, before anything runs."""

import pytest

import pdts
from pdts.grid import (
    LocalBackend, RunSpec, build_grid, plan, resolve_spec, run_grid, run_label,
)
from pdts.runs import RunDir

TINY = {"iterations": 4, "eval_every": 2, "test_tasks": 10, "validation_tasks": 5,
        "eval_points": 10, "log_every": 2}


def test_build_grid_names_folders_by_label_and_seed(tmp_path):
    specs = build_grid("sinusoid", ["erm", "pdts"], [0, 1], tmp_path, sweeps={"gamma": [0.5]},
                       tag="t")
    assert [s.label for s in specs] == ["erm__gamma=0.5__t"] * 2 + ["pdts__gamma=0.5__t"] * 2
    assert specs[1].run_dir == str(tmp_path / "erm__gamma=0.5__t" / "seed1")
    assert run_label("pdts", {"b": 1, "a": "x y"}) == "pdts__a=xy__b=1"


def test_two_specs_on_one_folder_are_refused_before_anything_is_written(tmp_path):
    folder = str(tmp_path / "same")
    specs = [RunSpec("sinusoid", "erm", 0, folder, overrides=TINY),
             RunSpec("sinusoid", "erm", 1, folder, overrides=TINY)]
    with pytest.raises(pdts.InputDataError, match="same is used 2 times"):
        run_grid(specs, show_progress=False)
    assert not (tmp_path / "same").exists()


def test_a_bad_spec_anywhere_stops_the_whole_grid_before_writing(tmp_path):
    specs = build_grid("sinusoid", ["erm"], [0, 1], tmp_path, overrides=TINY)
    specs.append(RunSpec("sinusoid", "erm", 2, str(tmp_path / "x"),
                         overrides={**TINY, "iterations": -1}))
    with pytest.raises(pdts.InputDataError, match="`iterations` must be"):
        plan(specs, resume=False)
    assert list(tmp_path.iterdir()) == []


def test_plan_skips_finished_runs_and_wants_resume_for_unfinished_ones(tmp_path):
    [done, half] = build_grid("sinusoid", ["erm"], [0, 1], tmp_path, overrides=TINY)
    with RunDir(done.run_dir) as run:
        run.start(resolve_spec(done), resume=False)
        run.finish({"final": {}})
    with RunDir(half.run_dir) as run:
        run.start(resolve_spec(half), resume=False)
    with pytest.raises(pdts.InputDataError, match=r"holds 1 unfinished run\(s\).*--resume"):
        plan([done, half], resume=False)
    todo, skipped = plan([done, half], resume=True)
    assert todo == [half] and [s["run_dir"] for s in skipped] == [done.run_dir]


def test_local_backend_wants_at_least_one_worker():
    with pytest.raises(pdts.InputDataError, match="`workers` must be an integer >= 1; got 0"):
        LocalBackend(0)
    assert LocalBackend().workers >= 1
