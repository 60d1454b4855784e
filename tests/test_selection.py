import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pdts
from pdts.selection import select_exhaustive, subset_objective
from pdts.testing import reference_select_diverse

OBJECTIVES = ["sum", "min", "sum_squared"]


def _instance(seed, n=40, d=2):
    rng = np.random.default_rng(seed)
    return rng.random((n, d)), rng.normal(size=n)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_gamma_zero_is_top_k(objective):
    points, scores = _instance(0, n=100)
    picked = pdts.select_diverse(points, scores, 10, 0.0, objective=objective)
    assert np.array_equal(picked, pdts.top_k(scores, 10))


@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize("gamma", [0.3, 2.0, 50.0])
@pytest.mark.parametrize("seed", range(5))
def test_vectorised_matches_loop(objective, gamma, seed):
    points, scores = _instance(seed, n=60, d=3)
    fast = pdts.select_diverse(points, scores, 8, gamma, objective=objective)
    slow = reference_select_diverse(points, scores, 8, gamma, objective=objective)
    assert np.array_equal(fast, slow)


def test_picks_are_unique_and_large_gamma_spreads_out():
    rng = np.random.default_rng(1)
    points = rng.random((500, 2))
    scores = -np.linalg.norm(points - 0.5, axis=1)  # peak in the centre
    greedy = pdts.select_diverse(points, scores, 16, 1e4, objective="min")
    topk = pdts.top_k(scores, 16)
    assert len(set(greedy.tolist())) == 16

    def spread(idx):
        sub = points[idx]
        return np.linalg.norm(sub[:, None] - sub[None], axis=-1)[np.triu_indices(16, 1)].min()

    assert spread(greedy) > 5 * spread(topk)


@pytest.mark.parametrize("seed", range(15))
def test_sum_greedy_is_within_borodin_bound(seed):
    # Borodin's greedy (scores halved) is a 2-approximation of sum(a) + lam * sum_pairs(d)
    # for metric d and non-negative scores; shifting scores by a constant is free at fixed k.
    rng = np.random.default_rng(seed)
    points, scores = rng.random((11, 2)), rng.random(11) * 3
    k, gamma = 4, float(rng.choice([1.0, 10.0, 100.0]))
    greedy = pdts.select_diverse(points, scores, k, gamma, objective="sum")
    best = select_exhaustive(points, scores, k, gamma, objective="sum")
    f_greedy = subset_objective(points, scores, greedy, gamma, objective="sum")
    f_best = subset_objective(points, scores, best, gamma, objective="sum")
    assert f_best >= f_greedy - 1e-12
    assert f_greedy >= 0.5 * f_best


@pytest.mark.parametrize("seed", range(15))
def test_min_greedy_with_equal_scores_is_a_2_approximate_dispersion(seed):
    rng = np.random.default_rng(100 + seed)
    points, scores = rng.random((12, 2)), np.zeros(12)
    greedy = pdts.select_diverse(points, scores, 4, 1.0, objective="min")
    best = select_exhaustive(points, scores, 4, 1.0, objective="min")
    f_greedy = subset_objective(points, scores, greedy, 1.0, objective="min")
    f_best = subset_objective(points, scores, best, 1.0, objective="min")
    assert f_best >= f_greedy - 1e-12 and f_greedy >= 0.5 * f_best


def test_exhaustive_finds_the_optimum_the_greedy_may_miss():
    # the greedy is an approximation: across random instances it must sometimes be strictly
    # worse than the exhaustive optimum, otherwise the brute-force check proves nothing
    gaps = []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        points, scores = rng.random((10, 2)), rng.random(10)
        g = pdts.select_diverse(points, scores, 4, 20.0)
        b = select_exhaustive(points, scores, 4, 20.0)
        gaps.append(subset_objective(points, scores, b, 20.0)
                    - subset_objective(points, scores, g, 20.0))
    assert max(gaps) > 1e-9 and min(gaps) >= -1e-12


def test_proposition_2_topk_concentrates_diversity_keeps_coverage():
    """Paper Prop. 2: with a unimodal score, the probability that all top-B picks fall in an
    eps-neighbourhood of the maximiser grows with the pool size and tends to 1. Diversity
    selection keeps covering the space at the same pool sizes."""
    rng = np.random.default_rng(0)
    b, eps, trials = 8, 0.1, 200
    peak = np.array([0.3, 0.7])

    def f(x):
        return -np.linalg.norm(x - peak, axis=-1)

    concentration, coverage_topk, coverage_div = [], [], []
    for ratio in (2, 8, 32, 128):
        inside, spread_t, spread_d = 0, [], []
        for _ in range(trials):
            pool = rng.random((ratio * b, 2))
            scores = f(pool)
            top = pdts.top_k(scores, b)
            inside += bool(np.all(scores[top] >= -eps))
            div = pdts.select_diverse(pool, scores, b, 1000.0, objective="sum")
            spread_t.append(np.linalg.norm(pool[top] - pool[top].mean(0), axis=1).mean())
            spread_d.append(np.linalg.norm(pool[div] - pool[div].mean(0), axis=1).mean())
        concentration.append(inside / trials)
        coverage_topk.append(np.mean(spread_t))
        coverage_div.append(np.mean(spread_d))
    assert concentration == sorted(concentration) and concentration[-1] > 0.9
    assert concentration[0] < 0.1
    assert coverage_topk[-1] < 0.2 * coverage_topk[0]  # top-B collapses onto the peak
    assert min(coverage_div) > 0.25  # diversity still spans the unit square


def test_selectors_used_by_samplers():
    # raw and unit coordinates must differ, or a swap of the two would go unnoticed
    space = pdts.Box([0.0, 100.0], [1.0, 1000.0])
    pool = space.sample(40, np.random.default_rng(3))
    unit = space.to_unit(pool)
    scores = np.random.default_rng(4).normal(size=40)
    assert np.array_equal(pdts.TopK()(pool, unit, scores, 5), pdts.top_k(scores, 5))
    raw_pick = pdts.Diverse(2.0, objective="min", coords="raw")(pool, unit, scores, 5)
    unit_pick = pdts.Diverse(2.0, objective="min", coords="unit")(pool, unit, scores, 5)
    assert np.array_equal(raw_pick, pdts.select_diverse(pool, scores, 5, 2.0, objective="min"))
    assert np.array_equal(unit_pick, pdts.select_diverse(unit, scores, 5, 2.0, objective="min"))
    assert not np.array_equal(raw_pick, unit_pick)


def test_score_scale_weighs_scores_against_diversity():
    # one point far from a tight cluster: with the scores ignored (score_scale=0) the far point
    # is picked second; with heavily weighted scores the best-scored cluster members win
    points = np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01], [1.0, 1.0]])
    scores = np.array([3.0, 2.0, 1.9, 0.0])
    assert pdts.select_diverse(points, scores, 2, 1.0, score_scale=0.0).tolist() == [0, 3]
    assert pdts.select_diverse(points, scores, 2, 1.0, score_scale=100.0).tolist() == [0, 1]


def test_rank_transform_is_scale_free_and_order_preserving():
    from pdts.selection import transform_scores
    rng = np.random.default_rng(0)
    scores = rng.normal(size=50)
    q = transform_scores(scores, "rank")
    assert np.array_equal(np.argsort(q), np.argsort(scores))
    assert q.min() == pytest.approx(1 / 50) and q.max() == 1.0
    # any increasing map of the scores gives the same quantiles, so the same picks
    for f in (lambda s: 1e-3 * s, lambda s: 1e3 * s + 7, np.exp):
        assert np.array_equal(transform_scores(f(scores), "rank"), q)
    z = transform_scores(1e6 * scores + 3, "standardise")
    assert z.mean() == pytest.approx(0, abs=1e-12) and z.std() == pytest.approx(1)
    assert np.array_equal(transform_scores(np.ones(5), "standardise"), np.zeros(5))
    with pytest.raises(pdts.InputDataError, match="transform"):
        transform_scores(scores, "log")


def test_rank_scores_make_the_diverse_pick_independent_of_label_scale():
    from pdts.selection import Diverse
    rng = np.random.default_rng(1)
    unit = rng.random((400, 2))
    scores = np.sin(6 * unit[:, 0]) + unit[:, 1]
    select = Diverse(4.0, score_transform="rank")
    picks = select(unit, unit, scores, 16)
    for scale in (1e-3, 1e3):
        assert np.array_equal(select(unit, unit, scale * scores, 16), picks)
    # without the transform the same gamma means "ignore the scores" at one scale and
    # "top-k" at the other
    raw = Diverse(4.0)
    assert not np.array_equal(raw(unit, unit, 1e-3 * scores, 16), raw(unit, unit, 1e3 * scores, 16))
    assert set(raw(unit, unit, 1e3 * scores, 16)) == set(np.argsort(-scores)[:16])


def test_top_fraction_restricts_picks_to_the_best_scored_candidates():
    from pdts.selection import select_diverse_top
    rng = np.random.default_rng(2)
    points = rng.random((300, 2))
    scores = points[:, 0]
    picks = select_diverse_top(points, scores, 10, 0.2, 5.0, objective="min")
    assert len(set(picks)) == 10
    assert np.all(scores[picks] >= np.sort(scores)[-60])  # inside the top 20%
    assert picks[0] == int(np.argmax(scores))  # the greedy starts at the best candidate
    # fraction 1 is the plain greedy; a fraction below k/n still returns k picks
    assert np.array_equal(select_diverse_top(points, scores, 10, 1.0, 5.0, objective="min"),
                          pdts.select_diverse(points, scores, 10, 5.0, objective="min"))
    assert len(select_diverse_top(points, scores, 10, 0.001, 5.0)) == 10
    for bad in (0, 1.5, True, "half"):
        with pytest.raises(pdts.InputDataError, match="top_fraction"):
            select_diverse_top(points, scores, 10, bad, 1.0)


@pytest.mark.parametrize("objective", ["sum", "min"])
def test_pruned_candidates_never_win_so_the_picks_match_the_loop_reference(objective):
    from pdts.selection import _contenders, transform_scores
    rng = np.random.default_rng(3)
    points = rng.random((800, 2))
    scores = transform_scores(rng.normal(size=800), "rank")
    weight = 2.0 / (16 * 15) if objective == "sum" else 0.05
    kept = _contenders(points, 0.5 * scores, 16, weight, objective, np.zeros(2), np.ones(2))
    assert kept is not None and len(kept) < 800  # something was pruned
    gamma = 2.0 if objective == "sum" else 0.05
    picks = pdts.select_diverse(points, scores, 16, gamma, objective=objective)
    assert np.isin(picks, kept).all()
    np.testing.assert_array_equal(
        picks, reference_select_diverse(points, scores, 16, gamma, objective=objective))


@pytest.mark.parametrize("objective", ["sum", "min", "sum_squared"])
@pytest.mark.parametrize("dim", [2, 8])
def test_large_pool_ranks_only_the_contenders_and_picks_as_if_it_ranked_the_whole_pool(
        objective, dim):
    from pdts.selection import LARGE_POOL, _ranked_contenders, transform_scores
    rng = np.random.default_rng(dim)
    n = LARGE_POOL
    points, scores = rng.random((n, dim)), rng.normal(size=n)
    gamma = {"sum": 2.0, "min": 0.05, "sum_squared": 0.5}[objective]
    weight = gamma if objective == "min" else gamma / (32 * 31)
    kept, base, _ = _ranked_contenders(points, scores, 32, weight, objective, 0.5,
                                    np.zeros(dim), np.ones(dim))
    assert kept is not None and len(kept) < n // 2  # the shortcut was taken
    ranks = transform_scores(scores, "rank")
    np.testing.assert_array_equal(base, 0.5 * ranks[kept])
    full = pdts.select_diverse(points, ranks, 32, gamma, objective=objective)
    for bounds in (None, (0.0, 1.0)):
        fused = pdts.select_diverse(points, scores, 32, gamma, objective=objective,
                                    score_transform="rank", bounds=bounds)
        np.testing.assert_array_equal(fused, full)


def test_large_pool_rank_shortcut_handles_tied_scores():
    from pdts.selection import LARGE_POOL
    rng = np.random.default_rng(0)
    points = rng.random((LARGE_POOL, 3))
    scores = np.round(rng.normal(size=LARGE_POOL), 1)  # about 60 distinct values
    picks = pdts.select_diverse(points, scores, 16, 2.0, score_transform="rank")
    assert len(set(picks.tolist())) == 16
    # ties rank in some fixed order: every pick is a top-scored candidate or a far one
    again = pdts.select_diverse(points, scores, 16, 2.0, score_transform="rank")
    np.testing.assert_array_equal(picks, again)
    assert scores[picks].min() >= np.quantile(scores, 0.5)


@pytest.mark.parametrize("bounds", [(0.0,), (1.0, 0.0), ([0.0, 0.0, 0.0], 1.0), "unit"])
def test_bad_bounds_are_rejected_by_name(bounds):
    with pytest.raises(pdts.errors.InputDataError, match="`bounds` must"):
        pdts.select_diverse(np.zeros((5, 2)), np.arange(5.0), 2, 1.0, bounds=bounds)


@pytest.mark.parametrize("objective", ["min", "sum"])
def test_blocked_greedy_picks_as_one_pass_over_the_pool(objective, monkeypatch):
    # blocks of 7 candidates: the next pick is found block by block, ties to the first maximum
    import pdts.selection as selection
    rng = np.random.default_rng(5)
    points = rng.random((50, 2))
    scores = np.round(rng.normal(size=50), 1)  # ties across block boundaries
    whole = pdts.select_diverse(points, scores, 12, 0.3, objective=objective)
    monkeypatch.setattr(selection, "_BLOCK", 7)
    np.testing.assert_array_equal(
        pdts.select_diverse(points, scores, 12, 0.3, objective=objective), whole)
    np.testing.assert_array_equal(
        whole, reference_select_diverse(points, scores, 12, 0.3, objective=objective))


def test_large_pool_min_greedy_matches_the_float64_greedy():
    # float32, per-dimension products and |.| for rounding negatives: the same picks as the
    # float64 path on the same candidates (distinct random points: no near-ties)
    from pdts.selection import LARGE_POOL, _greedy_min
    rng = np.random.default_rng(2)
    points, scores = rng.random((LARGE_POOL, 8)), rng.random(LARGE_POOL)
    picks = pdts.select_diverse(points, scores, 24, 0.5, objective="min", score_scale=1.0)
    np.testing.assert_array_equal(picks, _greedy_min(points, scores, 24, 0.5))
    assert len(set(picks.tolist())) == 24


def test_min_greedy_keeps_duplicated_points_out_once_picked():
    points = np.repeat(np.random.default_rng(0).random((4, 2)), 3, axis=0)  # each point 3 times
    scores = np.arange(12.0)
    picks = pdts.select_diverse(points, scores, 12, 10.0, objective="min")
    assert sorted(picks.tolist()) == list(range(12))
    assert set(picks[:4] // 3) == {0, 1, 2, 3}  # the spread comes first


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 90), d=st.integers(1, 4), k=st.integers(1, 12), block=st.integers(1, 20),
       gamma=st.sampled_from([0.0, 0.05, 0.5, 3.0]), seed=st.integers(0, 2**16),
       coarse=st.booleans())
def test_lazy_min_greedy_picks_as_the_plain_greedy(n, d, k, block, gamma, seed, coarse):
    # blocks searched in order of stale bounds, picks folded late: the same picks as one block
    # searched every round, ties included (coarse grids and scores make many); without ties,
    # the same as the loop reference too (whose distance formula rounds differently on ties)
    import pdts.selection as selection
    rng = np.random.default_rng(seed)
    points, scores = rng.random((n, d)), rng.normal(size=n)
    if coarse:
        points, scores = np.round(points, 1), np.round(scores, 0)
    k = min(k, n)
    picks = {}
    for size in (block, n):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(selection, "_BLOCK", size)
            picks[size] = pdts.select_diverse(points, scores, k, gamma, objective="min")
    np.testing.assert_array_equal(picks[block], picks[n])
    if not coarse:
        np.testing.assert_array_equal(
            picks[n], reference_select_diverse(points, scores, k, gamma, objective="min"))


def test_large_pool_min_greedy_leaves_its_inputs_alone_in_one_dimension():
    # one dimension: the pool's transposed float32 copy could alias the caller's array
    from pdts.selection import LARGE_POOL, _greedy_min
    rng = np.random.default_rng(4)
    points = rng.random((LARGE_POOL, 1)).astype(np.float32)
    base = rng.random(LARGE_POOL).astype(np.float32)
    kept_points, kept_base = points.copy(), base.copy()
    picks = _greedy_min(points, base, 10, np.float32(0.5))
    np.testing.assert_array_equal(points, kept_points)
    np.testing.assert_array_equal(base, kept_base)
    np.testing.assert_array_equal(
        picks, _greedy_min(points.astype(np.float64), base.astype(np.float64), 10, 0.5))
