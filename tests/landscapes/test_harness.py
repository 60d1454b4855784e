import numpy as np
import pytest

from pdts.errors import InputDataError
from pdts.landscapes import get_family, run_landscape
from pdts.samplers import TaskSampler


class RankBy(TaskSampler):
    """Picks the top-B of a 64B prior pool by a known risk (sign=-1: the easiest tasks)."""

    name = "rank_by"

    def __init__(self, space, batch_size, *, seed, risk, sign=1.0):
        super().__init__(space, batch_size, seed=seed)
        self.risk, self.sign = risk, sign

    def _propose(self):
        pool = self.space.sample_pool(64 * self.batch_size, self._rng)
        return pool[np.argsort(-self.sign * self.risk(pool), kind="stable")[: self.batch_size]]

    def _observe(self, tasks, risks):
        return np.ones(tasks.shape[0])


def _oracle(family, sign=1.0):
    return lambda space, batch_size, seed: RankBy(space, batch_size, seed=seed,
                                                  risk=family.base_risk, sign=sign)


def _strip_timing(result):
    out = {k: v for k, v in result.items() if k not in ("final", "checkpoints")}
    out["final"] = {k: v for k, v in result["final"].items() if k != "ms_per_iteration"}
    out["checkpoints"] = {b: {k: v for k, v in c.items() if k != "ms_per_iteration"}
                          for b, c in result["checkpoints"].items()}
    return out


@pytest.mark.parametrize("name", ["narrow_bump", "pool", "sparse_8d"])
def test_the_oracle_beats_uniform_on_the_picked_risk_ratio(name):
    family = get_family(name)
    kwargs = dict(budget=20, batch_size=16, seed=0, mode="stationary")
    uniform = run_landscape(family, "erm", **kwargs)["final"]
    oracle = run_landscape(family, _oracle(family), **kwargs)["final"]
    easiest = run_landscape(family, _oracle(family, sign=-1.0), **kwargs)["final"]
    assert abs(uniform["picked_ratio"] - 1.0) < 0.15
    assert oracle["picked_ratio"] > 1.5 * uniform["picked_ratio"]
    assert easiest["picked_ratio"] < uniform["picked_ratio"]
    assert oracle["top10_hit"] > 0.9 > 0.2 > uniform["top10_hit"]
    assert easiest["top10_hit"] == 0.0


def test_training_on_hard_tasks_beats_uniform_on_final_cvar():
    family = get_family("two_regions")
    kwargs = dict(budget=50, batch_size=16, seed=0)
    uniform = run_landscape(family, "erm", **kwargs)
    oracle = run_landscape(family, _oracle(family), **kwargs)
    easiest = run_landscape(family, _oracle(family, sign=-1.0), **kwargs)
    assert oracle["final"]["cvar0.9"] < uniform["final"]["cvar0.9"] < uniform["initial"]["cvar0.9"]
    assert easiest["final"]["cvar0.9"] > uniform["final"]["cvar0.9"]


def test_stationary_mode_leaves_the_risk_unchanged():
    result = run_landscape("wide_bump", "erm", budget=10, batch_size=8, seed=0, mode="stationary")
    for key in ("cvar0.9", "cvar0.5", "mean"):
        assert result["final"][key] == result["initial"][key]


def test_drm_pays_twice_the_evaluations_and_trains_on_harder_tasks():
    kwargs = dict(budget=30, batch_size=16, seed=1)
    erm = run_landscape("boundary", "erm", **kwargs)["final"]
    drm = run_landscape("boundary", "drm", **kwargs)["final"]
    assert erm["evaluations"] == 30 * 16 and drm["evaluations"] == 2 * 30 * 16
    assert drm["trained_ratio"] > 1.2 * drm["picked_ratio"]
    assert erm["trained_ratio"] == pytest.approx(erm["picked_ratio"], rel=1e-12)


def test_same_seed_same_run_and_other_seed_other_run():
    kwargs = dict(budget=12, batch_size=8, checkpoints=[5])
    a = run_landscape("heavy_tailed", "gdrm", seed=3, **kwargs)
    b = run_landscape("heavy_tailed", "gdrm", seed=3, **kwargs)
    c = run_landscape("heavy_tailed", "gdrm", seed=4, **kwargs)
    assert _strip_timing(a) == _strip_timing(b)
    assert a["final"]["cvar0.9"] != c["final"]["cvar0.9"]


def test_model_based_run_is_deterministic_and_measures_pcc():
    kwargs = dict(budget=6, batch_size=8, seed=0, pcc_every=3)
    a = run_landscape("wide_bump", "mpts", **kwargs)
    b = run_landscape("wide_bump", "mpts", **kwargs)
    assert _strip_timing(a) == _strip_timing(b)
    assert a["final"]["pcc"] is not None and -1.0 <= a["final"]["pcc"] <= 1.0
    assert run_landscape("wide_bump", "erm", **kwargs)["final"]["pcc"] is None


def test_measuring_pcc_does_not_change_the_run():
    kwargs = dict(budget=6, batch_size=8, seed=2)
    often = run_landscape("narrow_bump", "pdts", pcc_every=1, **kwargs)
    rarely = run_landscape("narrow_bump", "pdts", pcc_every=100, **kwargs)
    for key in ("cvar0.9", "picked_ratio", "trained_ratio", "top10_hit"):
        assert often["final"][key] == rarely["final"][key]


@pytest.mark.parametrize("method,budget,mark", [("drm", 20, 7), ("pdts", 6, 3)])
def test_checkpoints_equal_separate_shorter_runs(method, budget, mark):
    # the grid script runs every budget as a checkpoint of one trajectory; this is why it may
    long = run_landscape("cliff", method, budget=budget, batch_size=8, seed=0,
                         checkpoints=[mark], pcc_every=mark)
    short = run_landscape("cliff", method, budget=mark, batch_size=8, seed=0, pcc_every=mark)
    assert _strip_timing(short)["final"] == {
        k: v for k, v in long["checkpoints"][str(mark)].items() if k != "ms_per_iteration"}


def test_settings_reach_the_sampler_and_picks_can_be_recorded():
    result = run_landscape("pool", "drm", budget=4, batch_size=8, seed=0,
                           settings={"alpha": 0.75}, record_picks=True)
    assert result["final"]["evaluations"] == 4 * 32
    assert result["picks"].shape == (4 * 32, 3) and result["pick_weights"].sum() == 4 * 8


def test_bad_arguments_are_clear_errors():
    with pytest.raises(InputDataError, match="mode"):
        run_landscape("pool", "erm", budget=2, batch_size=4, seed=0, mode="frozen")
    with pytest.raises(InputDataError, match="checkpoints"):
        run_landscape("pool", "erm", budget=2, batch_size=4, seed=0, checkpoints=[2])
    with pytest.raises(InputDataError, match="budget"):
        run_landscape("pool", "erm", budget=0, batch_size=4, seed=0)
