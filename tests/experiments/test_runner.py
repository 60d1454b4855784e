"""The shared runner: schedule, selection, checkpoints and resume, on a tiny toy experiment."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pdts.experiments import Evaluation, Metric, Schedule, run, summarise
from pdts.runs import RunDir

RESULT_KEYS = {"benchmark", "method", "label", "seed", "preset", "final", "final_per_task",
               "selected", "evaluations", "budget", "timing", "metadata", "resumes", "extra"}


class Toy:
    """A weight that drifts down noisily; its per-task 'losses' are functions of the weight."""

    def __init__(self, budget=10, eval_every=4, log_every=3, granule=1, higher=False,
                 selection="val_mean", dense_tail=0):
        self.schedule = Schedule(budget, eval_every, log_every, dense_tail)
        self.metric = Metric("toy loss", higher_is_better=higher, split="test")
        self.selection = selection
        self.granule = granule
        self.rng = np.random.default_rng(7)
        self.n, self.w, self.steps = 0, 5.0, 0
        self.closed = False

    def counter(self):
        return self.n

    def train(self, until):
        while self.n < until:
            self.n += self.granule
            self.steps += 1
            self.w = 0.8 * self.w + float(self.rng.normal(0.0, 1.0))

    def train_record(self):
        return {"w": self.w}

    def evaluate(self):
        return Evaluation({"test": np.array([self.w, self.w + 1.0, 2 * self.w]),
                           "val": np.array([abs(self.w - 1.0)])}, extra={"steps": self.steps})

    def finish(self):
        return {"evaluations": self.steps, "extra": {"w": self.w}}

    def metadata(self):
        return {"metric": dataclasses.asdict(self.metric), "budget_unit": "iteration",
                "task_space": None, "axis_names": [], "ood": None, "histogram": None}

    def timers(self):
        return {"toy": 0.0}

    def state_dict(self):
        return {"n": self.n, "w": self.w, "steps": self.steps,
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state):
        self.n, self.w, self.steps = state["n"], state["w"], state["steps"]
        self.rng.bit_generator.state = state["rng"]

    def close(self):
        self.closed = True


CONFIG = {"benchmark": "toy", "method": "erm", "seed": 0, "preset": "default", "label": ""}


def _run(path, **kwargs):
    toy = Toy(**kwargs)
    result = run(lambda: toy, CONFIG, RunDir(path))
    return toy, result, RunDir(path).read_metrics()


def _at(records, kind):
    return [r["iteration"] for r in records if r["kind"] == kind]


def test_schedule_evaluates_at_zero_every_n_and_at_the_end(tmp_path):
    toy, result, records = _run(tmp_path, budget=10, eval_every=4, log_every=3)
    assert _at(records, "eval") == [0, 4, 8, 10]
    assert _at(records, "train") == [3, 6, 9]
    assert result["final"] == [r for r in records if r["kind"] == "eval"][-1]
    assert result["budget"] == 10 and toy.steps == 10 and toy.closed
    assert RunDir(tmp_path).load_checkpoint()["iteration"] == 10


def test_schedule_with_an_overshooting_counter(tmp_path):
    # the counter moves 3 at a time: events fire at the first counter past each point
    _, result, records = _run(tmp_path, budget=10, eval_every=4, log_every=5, granule=3)
    assert _at(records, "eval") == [0, 6, 9, 12]
    assert _at(records, "train") == [6, 12]
    assert result["final"]["iteration"] == 12


def test_dense_tail_evaluates_after_each_of_the_last_units(tmp_path):
    toy, result, records = _run(tmp_path, budget=20, eval_every=8, log_every=5, dense_tail=4)
    assert _at(records, "eval") == [0, 8, 16, 17, 18, 19, 20]
    assert toy.steps == 20 and result["final"]["iteration"] == 20
    # training is the same as without the extra evaluations
    plain, _, _ = _run(tmp_path / "plain", budget=20, eval_every=8, log_every=5)
    assert plain.w == toy.w


def test_dense_tail_of_the_whole_budget_and_with_an_overshooting_counter(tmp_path):
    _, _, records = _run(tmp_path / "all", budget=5, eval_every=4, log_every=5, dense_tail=5)
    assert _at(records, "eval") == [0, 1, 2, 3, 4, 5]
    _, _, records = _run(tmp_path / "coarse", budget=10, eval_every=4, log_every=5, granule=3,
                         dense_tail=3)
    assert _at(records, "eval") == [0, 6, 9, 12]


def test_schedule_next_eval_is_the_regular_one_without_a_tail():
    schedule = Schedule(250, 25, 1)
    assert [schedule.next_eval(c) for c in (0, 24, 25, 240, 249)] == [25, 25, 50, 250, 250]
    tail = Schedule(250, 25, 1, dense_tail=10)
    assert [tail.next_eval(c) for c in (0, 225, 239, 240, 241, 249)] == [25, 241, 241, 241, 242,
                                                                         250]


def test_eval_record_summarises_every_split_with_the_metric_direction(tmp_path):
    for higher in (False, True):
        _, result, records = _run(tmp_path / str(higher), higher=higher)
        final = result["final"]
        per_task = result["final_per_task"]
        assert len(per_task) == 3 and final["steps"] == 10
        for key, value in summarise(per_task, "test", higher_is_better=higher).items():
            assert final[key] == pytest.approx(value)
        assert {"val_mean", "val_cvar0.9"} <= set(final)


@pytest.mark.parametrize("higher", [False, True])
def test_model_selection_keeps_the_best_evaluation(tmp_path, higher):
    _, result, records = _run(tmp_path, higher=higher, budget=40, eval_every=4)
    evals = [r for r in records if r["kind"] == "eval"]
    pick = max if higher else min
    best = pick(evals, key=lambda r: r["val_mean"])
    selected = result["selected"]
    assert selected["metric"] == "val_mean" and selected["iteration"] == best["iteration"]
    assert selected["score"] == best["val_mean"] and selected["metrics"] == best
    assert len(selected["per_task"]) == 3


def test_no_selection_gives_null(tmp_path):
    _, result, _ = _run(tmp_path, selection=None)
    assert result["selected"] is None


def test_result_schema(tmp_path):
    _, result, _ = _run(tmp_path)
    assert RESULT_KEYS <= set(result)
    assert result["evaluations"] == 10 and result["resumes"] == 0
    assert result["metadata"]["pearson"] is False
    assert set(result["timing"]) == {"train_s", "eval_s", "checkpoint_s", "toy_s"}
    assert RunDir(tmp_path).read_result() == result


def _without_timing(result):
    return {k: v for k, v in result.items() if k not in ("timing", "resumes")}


@pytest.mark.parametrize("crash_at", [1, 2, 6])
def test_resume_equals_an_uninterrupted_run(tmp_path, monkeypatch, crash_at):
    # crash 6 falls in the dense tail (evaluations 0 4 8 12 16 17 18 19 20)
    _, full, full_records = _run(tmp_path / "full", budget=20, eval_every=4, log_every=3,
                                 dense_tail=4)

    original = RunDir.save_checkpoint
    calls = []

    def crash(self, state):
        original(self, state)
        calls.append(state["iteration"])
        if len(calls) == crash_at:
            raise KeyboardInterrupt("simulated crash")

    monkeypatch.setattr(RunDir, "save_checkpoint", crash)
    cut = RunDir(tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):
        run(lambda: Toy(budget=20, eval_every=4, log_every=3, dense_tail=4), CONFIG, cut)
    monkeypatch.setattr(RunDir, "save_checkpoint", original)
    assert not cut.finished
    resumed = run(lambda: Toy(budget=20, eval_every=4, log_every=3, dense_tail=4), CONFIG, cut,
                  resume=True)
    assert resumed["resumes"] == 1
    assert _without_timing(resumed) == _without_timing(full)
    assert cut.read_metrics() == full_records


def test_a_run_cut_before_its_first_checkpoint_restarts_cleanly(tmp_path, monkeypatch):
    _, full, full_records = _run(tmp_path / "full")
    cut = RunDir(tmp_path / "cut")

    def crash(self, state):
        raise KeyboardInterrupt("simulated crash before the first checkpoint")

    monkeypatch.setattr(RunDir, "save_checkpoint", crash)
    with pytest.raises(KeyboardInterrupt):
        run(lambda: Toy(), CONFIG, cut)
    monkeypatch.undo()
    resumed = run(lambda: Toy(), CONFIG, cut, resume=True)
    assert cut.read_metrics() == full_records  # one iteration-0 evaluation, not two
    assert _without_timing(resumed) == _without_timing(full)


def test_progress_reports_integers_up_to_the_budget(tmp_path):
    ticks = []
    run(lambda: Toy(budget=10, eval_every=4, log_every=3), CONFIG, RunDir(tmp_path),
        progress=lambda done, total: ticks.append((done, total)))
    assert ticks[-1] == (10, 10)
    assert all(isinstance(d, int) and t == 10 for d, t in ticks)
    assert [d for d, _ in ticks] == sorted(d for d, _ in ticks)



def test_result_names_the_code_and_the_resolved_sampler(tmp_path):
    import json

    import pdts

    toy = Toy()
    toy.sampler = pdts.make_sampler("pdts", pdts.Box([0.0], [1.0]), batch_size=2, seed=0)
    result = run(lambda: toy, CONFIG, RunDir(tmp_path))
    prov = result["provenance"]
    assert prov["pdts"] == pdts.__version__
    assert prov["libraries"]["numpy"] == np.__version__
    assert prov["commit"] is None or len(prov["commit"]) == 40
    assert result["sampler"] == toy.sampler.describe()
    assert result["sampler"]["model"]["name"] == "random_features"  # a default, never set
    on_disk = json.loads((tmp_path / "result.json").read_text())
    assert on_disk["sampler"] == result["sampler"] and on_disk["provenance"] == prov
    assert "sampler" not in _run(tmp_path / "plain")[1]  # optional


def test_provenance_names_no_commit_for_a_package_outside_its_own_checkout(monkeypatch):
    import pdts.provenance as prov

    prov.provenance.cache_clear()
    monkeypatch.setattr(prov, "_git", lambda *args: None if args[0] == "ls-files" else "f" * 40)
    try:
        assert prov.provenance()["commit"] is None and prov.provenance()["dirty"] is None
    finally:
        prov.provenance.cache_clear()


def test_a_run_records_the_checkout_it_started_on_not_the_one_it_ended_on(tmp_path, monkeypatch):
    import pdts.provenance as prov

    head = ["a" * 40]
    answers = {"ls-files": "provenance.py", "status": ""}
    monkeypatch.setattr(prov, "_git", lambda *args: answers.get(args[0], head[0]))

    class Moving(Toy):
        def train(self, until):
            head[0] = "b" * 40  # commits land while the run trains
            super().train(until)

    prov.provenance.cache_clear()
    try:
        result = run(Moving, CONFIG, RunDir(tmp_path))
    finally:
        prov.provenance.cache_clear()
    assert result["provenance"]["commit"] == "a" * 40
