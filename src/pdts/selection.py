"""Subset selection: pick `k` of `n` scored candidates.

`top_k` is MPTS's rule. `select_diverse` is PDTS's diversity-regularised greedy (Borodin et al.,
"Max-sum diversification", 2012/2017), in the variants the authors' code uses:

- ``objective="sum"`` (the authors' sinusoid code): each round adds
  ``argmax_u  score_scale * a(u) + gamma * sum_{j in S} ||u - j|| / (k (k - 1))``.
  With ``score_scale=0.5`` (the default, the authors' halving) this is Borodin's greedy for
  ``F(S) = sum_{u in S} a(u) + lam * sum_{pairs {i,j} in S} ||i - j||``, ``lam = gamma/(k(k-1))``,
  which is a 2-approximation for any metric: ``F(greedy) >= F(OPT) / 2`` when scores are
  non-negative. Since ``|S| = k`` is fixed, adding a constant to all scores changes neither the
  greedy nor the optimum, so the bound holds for ``F`` with scores shifted to ``a - min(a)``.
- ``objective="min"`` (the authors' DR code): the distance term is
  ``gamma * min_{j in S} ||u - j||``
  (0 while S is empty; no ``1/(k(k-1))`` factor). With equal scores this is farthest-point
  traversal, a 2-approximation of max-min dispersion; with scores it is a heuristic.
- ``objective="sum_squared"`` (the paper's Eq. 5): like "sum" with squared distances. Squared
  Euclidean distance is not a metric, so no approximation bound is claimed.

Running per-candidate sums (or values, for "min") make every round O(n d): O(k n d) time,
O(n d) memory.
"""

from __future__ import annotations

import math
from itertools import combinations
from typing import Any

import numpy as np

from pdts.errors import InputDataError, as_float_array, check_choice, check_nonnegative
from pdts.errors import check_positive_int

OBJECTIVES = ("sum", "min", "sum_squared")
LARGE_POOL = 65536


def _check_inputs(points: Any, scores: Any, k: Any) -> tuple[np.ndarray, np.ndarray, int]:
    points = as_float_array(points, "points")
    if points.ndim == 1:
        points = points[:, None]
    if points.ndim != 2:
        raise InputDataError(f"`points` must have shape (n, d); got shape {points.shape}")
    scores = as_float_array(scores, "scores", ndim=1)
    if scores.shape[0] != points.shape[0]:
        raise InputDataError(
            f"`scores` must have one entry per point ({points.shape[0]}); got {scores.shape[0]}"
        )
    k = check_positive_int(k, "k")
    if k > points.shape[0]:
        raise InputDataError(
            f"`k` must be <= the number of points; got {k} > {points.shape[0]}"
        )
    return points, scores, k


TRANSFORMS = ("none", "rank", "standardise")


def transform_scores(scores: Any, transform: str) -> np.ndarray:
    """Put acquisition scores on a scale the diversity weight can be set against.

    "none" keeps them. "rank" maps them to their quantile in the pool, `(rank + 1) / n` in
    (0, 1]: the greedy then trades "how far up the predicted-risk order" against distance, which
    means the same for any risk model, label scale or tail. "standardise" z-scores them over the
    pool (std 1; constant scores become 0).
    """
    scores = as_float_array(scores, "scores", ndim=1)
    check_choice(transform, "transform", TRANSFORMS)
    return _transform(scores, transform)


def _transform(scores: np.ndarray, transform: str) -> np.ndarray:
    """`transform_scores` for validated arguments."""
    if transform == "none":
        return scores
    if transform == "rank":
        ranks = np.empty(scores.shape[0])
        # quicksort: 2x faster than a stable sort on 10^6 floats; tied scores (a measure-zero
        # event for a posterior draw) get distinct but still deterministic ranks
        ranks[np.argsort(scores)] = np.arange(1, scores.shape[0] + 1)
        return ranks / scores.shape[0]
    std = float(scores.std())
    return (scores - scores.mean()) / std if std > 0 else np.zeros_like(scores)


def top_k(scores: Any, k: int) -> np.ndarray:
    """Indices of the `k` largest scores, best first; ties go to the lower index."""
    scores = as_float_array(scores, "scores", ndim=1)
    k = check_positive_int(k, "k")
    if k > scores.shape[0]:
        raise InputDataError(f"`k` must be <= len(scores); got {k} > {scores.shape[0]}")
    return np.argsort(-scores, kind="stable")[:k]


def select_diverse(
    points: Any,
    scores: Any,
    k: int,
    gamma: float,
    *,
    objective: str = "sum",
    score_scale: float = 0.5,
    pair_normalise: bool = True,
    score_transform: str = "none",
    bounds: tuple[Any, Any] | None = None,
) -> np.ndarray:
    """Greedy diversity-regularised selection of `k` of `n` candidates.

    Args:
        points: `n x d` candidate coordinates in which distances are measured (pass unit-cube
            coordinates for scale-free distances, raw identifiers to match the sinusoid code).
        scores: `n` acquisition values, higher is better.
        k: subset size.
        gamma: diversity weight; 0 gives exactly `top_k(scores, k)` (for pools of
            `LARGE_POOL` or more, which are processed in float32: up to float32 ties).
        objective: "sum", "min" or "sum_squared" (see the module docstring).
        score_scale: finite factor >= 0 on the scores in each greedy step (0.5 in the authors'
            code and in Borodin's algorithm; 0 ignores the scores).
        pair_normalise: divide the "sum"/"sum_squared" term by `k (k - 1)` like the authors'
            sinusoid code (ignored for "min").
        score_transform: `transform_scores` applied to `scores` over the pool first. For pools
            of `LARGE_POOL` or more, "rank" ranks only the candidates that can win a round
            (tied scores rank in an arbitrary but fixed order, as in `transform_scores`).
        bounds: `(low, high)` of a box known to contain every point, e.g. `(0, 1)` for
            unit-cube coordinates; it only bounds the distance terms to skip candidates that
            cannot win a round, so a box that misses points can change the picks. None: the
            points' own bounding box (two passes over a large pool).

    Returns:
        `k` distinct indices into `points`, in the order they were picked.
    """
    points, scores, k = _check_inputs(points, scores, k)
    gamma = check_nonnegative(gamma, "gamma")
    score_scale = check_nonnegative(score_scale, "score_scale")
    check_choice(objective, "objective", OBJECTIVES)
    check_choice(score_transform, "score_transform", TRANSFORMS)
    n = points.shape[0]
    weight = gamma
    if objective != "min" and pair_normalise and k > 1:
        weight = gamma / (k * (k - 1))
    # pools of LARGE_POOL+ candidates work in float32: each round makes a few passes over the
    # whole pool, so halving its bytes halves the time; candidates whose objective values agree
    # to float32's 7 digits are interchangeable for a greedy heuristic
    dtype = np.float32 if n >= LARGE_POOL else np.float64
    low, high = _box(points, bounds)
    kept, base = None, None
    if dtype is np.float32 and score_transform == "rank" and score_scale > 0 and k < n:
        kept, base, points32 = _ranked_contenders(points, scores, k, weight, objective,
                                                  score_scale, low, high)
    if base is None:
        scores = _transform(scores, score_transform)
        kept = _contenders(points, score_scale * scores, k, weight, objective, low, high)
        if kept is not None:
            scores = scores[kept]
        base = score_scale * scores
        points = np.ascontiguousarray(points if kept is None else points[kept], dtype=dtype)
    else:
        points = points32
    base = base.astype(dtype, copy=False)
    if objective == "min":
        chosen = _greedy_min(points, base, k, dtype(weight))
    else:
        chosen = _greedy_sum(points, base, k, dtype(weight), squared=objective == "sum_squared")
    return chosen if kept is None else kept[chosen]


def _greedy_sum(points: np.ndarray, base: np.ndarray, k: int, weight: Any, *, squared: bool
                ) -> np.ndarray:
    """The "sum"/"sum_squared" greedy: running per-candidate sums of distances to the picks."""
    n, dtype = points.shape[0], points.dtype.type
    # squared distances from the newest pick via |x|^2 - 2 x.p + |p|^2: one mat-vec per round
    # instead of an n x d difference array (about 3x faster for large pools)
    sq_norms = np.einsum("nd,nd->n", points, points)
    diversity = np.zeros(n, dtype)
    value, dist = np.empty(n, dtype), np.empty(n, dtype)
    chosen = np.empty(k, dtype=np.int64)
    for t in range(k):
        if t == 0:
            value[:] = base
        else:
            np.multiply(diversity, weight, out=value)
            value += base
            value[chosen[:t]] = -np.inf  # t indices: cheaper than a length-n mask per round
        pick = int(np.argmax(value))
        chosen[t] = pick
        if t + 1 < k:
            np.matmul(points, points[pick], out=dist)
            dist *= dtype(-2.0)
            dist += sq_norms
            dist += sq_norms[pick]
            np.maximum(dist, dtype(0.0), out=dist)  # rounding can dip just below 0
            diversity += dist if squared else np.sqrt(dist, out=dist)
    return chosen


#: candidates per block of the "min" greedy: a block's arrays stay in cache through a round's
#: half-dozen passes, instead of each pass streaming the whole pool from memory
_BLOCK = 16384


def _greedy_min(points: np.ndarray, base: np.ndarray, k: int, weight: Any) -> np.ndarray:
    """The "min" greedy. A candidate's value is `base + weight * sqrt(min_j d2_j)` over the
    squared distances `d2_j` to the picks, which equals the `min_j (base + weight * d_j)` of the
    definition exactly (rounding is monotone): folding a pick into a block is one `minimum` on
    its running squared distances, and the value is formed only when the block is searched.

    Values only fall as picks are added, so a block's largest value when it was last searched
    bounds it from then on (Minoux's lazy greedy): each round searches blocks in order of their
    bounds and stops at the first whose bound is below the best value found, which is the
    block-wise form of `argmax` over the pool: ties go to the lowest index. A block folds the
    picks it missed in the order they were made, with the same operations, so its values are
    bit-identical to folding every pick into every block (on a 10^6 pool in 8-d the later
    rounds search a few of the 62 blocks).

    Float32 pools (`LARGE_POOL` or more) are read one dimension at a time (`p @ X^T` streams
    contiguous columns: 3x faster than per-row dot products at d = 8) and take `|.|` instead of
    clipping rounding negatives to 0 (NaN-aware `maximum` costs 5x more; both are within the
    formula's own float32 error). Float64 pools keep the row products and the clipping, so that
    their picks stay bit-identical to earlier releases.
    """
    n, dtype = points.shape[0], points.dtype.type
    large = dtype is np.float32
    sq_norms = np.einsum("nd,nd->n", points, points)
    # -2 x, so each round's product is -2 x.p directly: scaling by 2 is exact in binary
    # floating point, so the distances round exactly as |x|^2 - 2 x.p + |p|^2 computed in turn
    if large:  # transposed block by block: 2x faster than one strided copy of the pool
        cols = np.empty((points.shape[1], n), dtype)
        for start in range(0, n, _BLOCK):
            np.multiply(points[start:start + _BLOCK].T, dtype(-2.0),
                        out=cols[:, start:start + _BLOCK])
    rows = None if large else -2.0 * points
    picked = [int(np.argmax(base))]
    base = np.array(base, dtype=dtype)  # own copy: a pick's base becomes -inf
    near2 = np.full(n, np.inf, dtype)  # squared distance to the nearest pick folded in so far
    size = min(n, _BLOCK)
    dist, val = np.empty(size, dtype), np.empty(size, dtype)
    # the views each block works on, sliced once: (offset, products source, |x|^2, base,
    # nearest squared distance, two buffers)
    blocks = [(start, cols[:, start:start + size] if large else rows[start:start + size],
               sq_norms[start:start + size], base[start:start + size],
               near2[start:start + size], dist[:min(size, n - start)],
               val[:min(size, n - start)])
              for start in range(0, n, size)]
    bound = [math.inf] * len(blocks)  # each block's largest value when last searched
    folded = [0] * len(blocks)  # how many of `picked` each block has folded in
    order = every = range(len(blocks))
    zero, minus_inf = dtype(0.0), -np.inf
    while len(picked) < k:
        base[picked[-1]] = minus_inf  # its value is -inf from now on
        if len(blocks) > 1:  # sorting `every` with reverse=True keeps equal bounds in index order
            order = sorted(every, key=bound.__getitem__, reverse=True)
        best, pick = minus_inf, n
        for b_i in order:
            start, source, sq, b, near, d, v = blocks[b_i]
            if bound[b_i] < best or (bound[b_i] == best and start > pick):
                break  # no value in this block or a later one beats (or ties lower) the best
            for j in picked[folded[b_i]:]:
                if large:
                    np.matmul(points[j], source, out=d)
                else:
                    np.matmul(source, points[j], out=d)
                d += sq
                d += sq_norms[j]
                if large:
                    np.abs(d, out=d)
                else:
                    np.maximum(d, zero, out=d)  # rounding can dip just below 0
                np.minimum(near, d, out=near)
            folded[b_i] = len(picked)
            np.sqrt(near, out=v)
            v *= weight
            v += b
            i = int(v.argmax())
            bound[b_i] = v[i]
            if v[i] > best or (v[i] == best and start + i < pick):
                best, pick = v[i], start + i
        picked.append(pick)
    return np.asarray(picked, dtype=np.int64)


def _box(points: np.ndarray, bounds: tuple[Any, Any] | None) -> tuple[np.ndarray, np.ndarray]:
    if bounds is None:
        return points.min(axis=0), points.max(axis=0)
    d = points.shape[1]
    if not isinstance(bounds, (tuple, list)) or len(bounds) != 2:
        raise InputDataError(f"`bounds` must be None or a pair (low, high); got {bounds!r}")
    if all(type(b) is float and math.isfinite(b) for b in bounds) and bounds[0] <= bounds[1]:
        return np.full(d, bounds[0]), np.full(d, bounds[1])  # Diverse's unit cube, every step
    low, high = (as_float_array(b, "bounds") for b in bounds)
    if low.shape not in ((), (d,)) or high.shape not in ((), (d,)) or np.any(low > high):
        raise InputDataError(f"`bounds` must be (low, high) with low <= high, each a number or "
                             f"{d} numbers; got {bounds!r}")
    return np.broadcast_to(low, (d,)), np.broadcast_to(high, (d,))


def _contenders(points: np.ndarray, base: np.ndarray, k: int, weight: float,
                objective: str, low: np.ndarray, high: np.ndarray) -> np.ndarray | None:
    """Indices (ascending) of the candidates that can win some round of the greedy, or None if
    all can. Exact: the distance term of any candidate is at most `reach` (its bound over a
    batch inside the pool's bounding box), and some candidate among the `k` best by score is
    still unpicked in every round with a value >= the k-th best score, so a candidate with
    `score + reach` below that never wins. The greedy over the contenders, in their original
    order, makes the same picks (for rank scores and the sum greedy at gamma 2, about a third of
    the pool survives)."""
    n = points.shape[0]
    if k >= n:
        return None
    span = high - low
    diam2 = float(span @ span)
    reach = weight * {"sum": (k - 1) * math.sqrt(diam2), "sum_squared": (k - 1) * diam2,
                      "min": math.sqrt(diam2)}[objective]
    reach = reach * (1 + 1e-5) + 1e-12  # above any rounding of the distances
    if base.max() - base.min() <= reach:  # the whole score range is within reach: no cut
        return None
    kth = np.partition(base, n - k)[n - k]
    keep = base + reach >= kth
    return None if keep.all() else np.flatnonzero(keep)


def _ranked_contenders(points: np.ndarray, scores: np.ndarray, k: int, weight: float,
                       objective: str, score_scale: float, low: np.ndarray, high: np.ndarray
                       ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """`_contenders` for rank-transformed scores of a large pool without ranking all of it.

    Returns (contender indices ascending, their `score_scale * rank / n`, their points in
    float32), or (None, None, None) when nearly every candidate is a contender (then ranking
    the whole pool costs no more). Ranks are ordinal (ties in a fixed order). Two exact cuts:
    only the `m` best ranks can beat the k-th best with the largest distance term of any
    candidate (a partition, no sort of the pool), then each of those is kept only if its own
    bound, from the farthest corner of the pool's bounding box from it, reaches the k-th best.
    """
    n = points.shape[0]
    span = high - low
    # float32 distances |x|^2 - 2 x.p + |p|^2 can exceed the true ones by up to about
    # 2 sqrt(eps32) max|x| each: part of the bound, so that no winner is ever cut
    slack = 1e-3 * float(np.sqrt(np.maximum(low * low, high * high).sum())) + 1e-12
    terms = {"sum": k - 1, "sum_squared": k - 1, "min": 1}[objective]

    def reach(far: np.ndarray | float) -> np.ndarray | float:
        far = far * (1 + 1e-5) + slack
        return weight * terms * (far * far if objective == "sum_squared" else far)

    kth = score_scale * ((n - k + 1) / n)
    # one rank of margin for the rounding of this float comparison; the second cut is exact
    lowest_rank = math.ceil((kth - reach(math.sqrt(float(span @ span)))) * n / score_scale) - 1
    m = n - max(1, lowest_rank) + 1
    if m > n // 2:
        return None, None, None
    threshold = np.partition(scores, n - m)[n - m]
    top = scores > threshold
    tied = np.flatnonzero(scores == threshold)
    top[tied[len(tied) - (m - int(top.sum())):]] = True
    top = np.flatnonzero(top)
    ranks = np.empty(m)
    ranks[np.argsort(scores[top])] = np.arange(n - m + 1, n + 1)
    base = score_scale * (ranks / n)
    sub = points[top].astype(np.float32)
    # the farthest corner is (high - low) / 2 + |x - mid| away along each axis
    off = np.abs(sub - ((low + high) / 2).astype(np.float32))
    off += (span / 2).astype(np.float32)
    far = np.sqrt(np.einsum("nd,nd->n", off, off), dtype=np.float64)
    keep = base + reach(far) >= kth
    return top[keep], base[keep], sub[keep]


def select_diverse_top(
    points: Any, scores: Any, k: int, top_fraction: float, gamma: float, **options: Any,
) -> np.ndarray:
    """`select_diverse` restricted to the `max(k, ceil(top_fraction * n))` best-scored points.

    The scores only decide *which region* is hard; the greedy then spreads the batch over it.
    This makes the balance between score and diversity independent of the scores' scale (the
    plain greedy trades score units against distance units, so the same gamma means "top-k"
    for one risk model and "ignore the scores" for another). Training uniformly on the hardest
    fraction of the tasks is the (sub)gradient of CVaR at that level, which is the quantity a
    robust learner wants to lower. Ties in score keep the lower index.

    Returns:
        `k` distinct indices into `points`, in the order they were picked.
    """
    points, scores, k = _check_inputs(points, scores, k)
    if isinstance(top_fraction, bool) or not isinstance(top_fraction, (int, float)) or not (
            0 < top_fraction <= 1):
        raise InputDataError(f"`top_fraction` must be in (0, 1]; got {top_fraction!r}")
    keep = max(k, int(np.ceil(top_fraction * points.shape[0] - 1e-9)))
    order = np.argsort(-scores, kind="stable")[:keep]  # best first: ties -> the best starts
    return order[select_diverse(points[order], scores[order], k, gamma, **options)]


def subset_objective(
    points: Any, scores: Any, subset: Any, gamma: float, *, objective: str = "sum",
    pair_normalise: bool = True, k: int | None = None,
) -> float:
    """The set function the greedy approximates, for a given subset.

    "sum"/"sum_squared": ``sum_{u in S} a(u) + lam * sum_{pairs} d(i, j)`` with
    ``lam = gamma / (k (k - 1))`` when `pair_normalise`; "min": ``sum a(u) + gamma * min_pair d``.
    """
    points = as_float_array(points, "points")
    if points.ndim == 1:
        points = points[:, None]
    scores = as_float_array(scores, "scores", ndim=1)
    idx = np.asarray(subset, dtype=np.int64)
    k = len(idx) if k is None else k
    sub = points[idx]
    dist = np.sqrt(((sub[:, None, :] - sub[None, :, :]) ** 2).sum(-1))
    iu = np.triu_indices(len(idx), 1)
    pair = dist[iu]
    total = float(scores[idx].sum())
    if objective == "min":
        return total + gamma * (float(pair.min()) if pair.size else 0.0)
    weight = gamma / (k * (k - 1)) if pair_normalise and k > 1 else gamma
    values = pair**2 if objective == "sum_squared" else pair
    return total + weight * float(values.sum())


def select_exhaustive(
    points: Any, scores: Any, k: int, gamma: float, *, objective: str = "sum",
    pair_normalise: bool = True, max_subsets: int = 2_000_000,
) -> np.ndarray:
    """The exact maximiser of `subset_objective` by enumeration, for tiny instances (tests)."""
    points, scores, k = _check_inputs(points, scores, k)
    check_choice(objective, "objective", OBJECTIVES)
    n = points.shape[0]
    count = 1
    for i in range(k):
        count = count * (n - i) // (i + 1)
    if count > max_subsets:
        raise InputDataError(
            f"`max_subsets` must cover all C({n}, {k}) = {count} subsets; got {max_subsets}"
        )
    best, best_value = None, -np.inf
    for subset in combinations(range(n), k):
        value = subset_objective(points, scores, subset, gamma, objective=objective,
                                 pair_normalise=pair_normalise)
        if value > best_value:
            best, best_value = subset, value
    return np.asarray(best, dtype=np.int64)


class TopK:
    """Selector: the `k` best scores (MPTS)."""

    def __call__(self, pool: np.ndarray, unit_pool: np.ndarray, scores: np.ndarray, k: int):
        return top_k(scores, k)

    def __repr__(self) -> str:
        return "TopK()"


class Diverse:
    """Selector: `select_diverse` with fixed settings (PDTS).

    Args:
        gamma: diversity weight.
        objective: "sum", "min" or "sum_squared".
        coords: measure distances on "unit"-cube coordinates (scale-free) or "raw" identifiers.
        score_scale, pair_normalise: as in `select_diverse`.
    """

    def __init__(self, gamma: float = 1.0, *, objective: str = "sum", coords: str = "unit",
                 score_scale: float = 0.5, pair_normalise: bool = True,
                 top_fraction: float | None = None, score_transform: str = "none") -> None:
        self.gamma = check_nonnegative(gamma, "gamma")
        self.objective = check_choice(objective, "objective", OBJECTIVES)
        self.coords = check_choice(coords, "coords", ("unit", "raw"))
        self.score_scale = check_nonnegative(score_scale, "score_scale")
        self.pair_normalise = bool(pair_normalise)
        if top_fraction is not None and (isinstance(top_fraction, bool) or not isinstance(
                top_fraction, (int, float)) or not 0 < top_fraction <= 1):
            raise InputDataError(f"`top_fraction` must be None or in (0, 1]; got {top_fraction!r}")
        self.top_fraction = None if top_fraction is None else float(top_fraction)
        self.score_transform = check_choice(score_transform, "score_transform", TRANSFORMS)

    def __call__(self, pool: np.ndarray, unit_pool: np.ndarray, scores: np.ndarray, k: int):
        points = unit_pool if self.coords == "unit" else pool
        if self.top_fraction is None:
            return select_diverse(points, scores, k, self.gamma, objective=self.objective,
                                  score_scale=self.score_scale,
                                  pair_normalise=self.pair_normalise,
                                  score_transform=self.score_transform,
                                  bounds=(0.0, 1.0) if self.coords == "unit" else None)
        scores = transform_scores(scores, self.score_transform)
        return select_diverse_top(points, scores, k, self.top_fraction, self.gamma,
                                  objective=self.objective, score_scale=self.score_scale,
                                  pair_normalise=self.pair_normalise)

    def __repr__(self) -> str:
        top = "" if self.top_fraction is None else f", top_fraction={self.top_fraction}"
        transform = ("" if self.score_transform == "none"
                     else f", score_transform={self.score_transform!r}")
        scale = "" if self.score_scale == 0.5 else f", score_scale={self.score_scale}"
        pairs = "" if self.pair_normalise else ", pair_normalise=False"
        return (f"Diverse(gamma={self.gamma}, objective={self.objective!r}, "
                f"coords={self.coords!r}{transform}{scale}{pairs}{top})")
