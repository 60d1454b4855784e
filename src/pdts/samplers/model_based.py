"""Samplers that score a candidate pool with the risk learner: MPTS, PDTS and the ablations.

All of them are one `ModelBasedSampler` with a different acquisition and selector:

==========  =====================  ==========================  =============
name        acquisition            selector                    default pool
==========  =====================  ==========================  =============
mpts        UCB over 20 z draws    top-B                       2 B
pdts        one posterior draw     diversity greedy            64 B
mpts+p      one posterior draw     top-B                       64 B
mpts+d      UCB over 20 z draws    diversity greedy            64 B
==========  =====================  ==========================  =============

Per iteration: draw `pool_size` candidates from the prior, score them, select `B`. `update` trains
the risk learner on whatever batch it is given (any size, any tasks in the space: the learner
conditions its next posterior on exactly that batch) and returns weights of 1.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import torch

from pdts.acquisition import Acquisition, PosteriorSampling, UpperConfidenceBound
from pdts.errors import InputDataError, check_choice, check_positive_int
from pdts.metrics import pearson
from pdts.risk_models import RiskLearnerConfig, RiskModel, make_risk_model
from pdts.samplers.base import TaskSampler
from pdts.seeding import SeedLike, torch_generator
from pdts.selection import Diverse, TopK
from pdts.spaces import FiniteSpace, IndexedSpace, TaskSpace

Selector = Callable[[np.ndarray, np.ndarray, np.ndarray, int], np.ndarray]


class ModelBasedSampler(TaskSampler):
    """Pool -> risk-learner posterior -> acquisition -> subset selection.

    Args:
        space, batch_size, seed: as for every sampler.
        acquisition: scores candidates from the risk learner.
        selector: picks `B` indices from the scored pool, called as
            `selector(pool, unit_pool, scores, B)`.
        pool_ratio: candidate pool size as a multiple of `B` (ignored if `pool_size` is given).
        pool_size: candidate pool size `B_hat`; must be >= `batch_size`.
        model_inputs: feed the risk learner "unit"-cube coordinates or "raw" identifiers.
        risk_model: the risk model: a name from `pdts.available_risk_models()` or a
            `RiskModel` instance built for this space's dimension. Default:
            `default_risk_model(space)`.
        risk_model_settings: settings for a risk model given by name.
        risk_learner: the authors' neural process with these settings (a `RiskLearnerConfig`
            or a dict of its fields); shorthand for `risk_model="neural_process"`.
        warmup_updates: sample uniformly until `update` has been called this many times (the
            risk learner still trains during warm-up).
        random_fraction: replace this fraction of each batch by random pool members that the
            selector did not pick, then shuffle (the authors' MPTS mixture; 0 disables it).
        track_pearson: before fitting on a batch, record in `stats["pearson"]` the correlation of
            the posterior-mean prediction with the realised risks.
    """

    name = "model_based"
    trains_risk_model = True

    def __init__(
        self,
        space: TaskSpace,
        batch_size: int,
        *,
        seed: SeedLike = None,
        acquisition: Acquisition,
        selector: Selector,
        pool_ratio: float = 64.0,
        pool_size: int | None = None,
        model_inputs: str = "unit",
        risk_model: str | RiskModel | None = None,
        risk_model_settings: dict[str, Any] | None = None,
        risk_learner: RiskLearnerConfig | dict[str, Any] | None = None,
        warmup_updates: int = 0,
        random_fraction: float = 0.0,
        track_pearson: bool = True,
    ) -> None:
        super().__init__(space, batch_size, seed=seed)
        if pool_size is None:
            if not isinstance(pool_ratio, (int, float)) or not pool_ratio >= 1:
                raise InputDataError(f"`pool_ratio` must be a number >= 1; got {pool_ratio!r}")
            pool_size = int(round(pool_ratio * self.batch_size))
        self.pool_size = check_positive_int(pool_size, "pool_size")
        if self.batch_size > self.pool_size:
            raise InputDataError(
                f"`batch_size` must be <= pool_size; got {self.batch_size} > {self.pool_size}"
            )
        self.model_inputs = check_choice(model_inputs, "model_inputs", ("unit", "raw"))
        self.warmup_updates = check_positive_int(warmup_updates, "warmup_updates", minimum=0)
        if not isinstance(random_fraction, (int, float)) or not 0 <= random_fraction <= 1:
            raise InputDataError(f"`random_fraction` must be in [0, 1]; got {random_fraction!r}")
        self.random_fraction = float(random_fraction)
        self.acquisition, self.selector = acquisition, selector
        self.track_pearson = bool(track_pearson)
        self.model = _build_model(space, risk_model, risk_model_settings, risk_learner,
                                  self._streams[1])
        self._zgen = torch_generator(self._streams[2])

    def _model_x(self, tasks: np.ndarray) -> np.ndarray:
        return self.space.to_unit(tasks) if self.model_inputs == "unit" else (
            self.space.features(tasks))

    def _propose(self) -> np.ndarray:
        if self.num_updates < self.warmup_updates:
            return self.space.sample(self.batch_size, self._rng)
        pool = self.space.sample_pool(self.pool_size, self._rng)
        if pool.shape[0] < self.batch_size:
            raise InputDataError(
                f"`batch_size` must be <= the candidate pool the space can supply; got "
                f"{self.batch_size} > {pool.shape[0]}"
            )
        unit_pool = self.space.to_unit(pool)
        raw_pool = self.space.features(pool)  # the tasks themselves, except for id spaces
        model_x = unit_pool if self.model_inputs == "unit" else raw_pool
        scores = self.acquisition(self.model, model_x, self._zgen)
        n_model = self.batch_size - math.floor(self.batch_size * self.random_fraction + 1e-9)
        picked = np.asarray(self.selector(raw_pool, unit_pool, scores, n_model),
                            dtype=np.int64)
        if n_model < self.batch_size:
            # pool members are i.i.d. from the prior, so the first unpicked ones are a random draw
            rest = np.setdiff1d(np.arange(pool.shape[0]), picked, assume_unique=True)
            picked = np.concatenate([picked, rest[: self.batch_size - n_model]])
            picked = self._rng.permutation(picked)
        return pool[picked]

    def predict(self, tasks: Any, num_samples: int = 20) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and std of the predicted risk of `n x d` tasks, on the risk model's
        own label scale (standardised for most models)."""
        tasks = self.space.check(tasks, "tasks")
        return self.model.predict(self._model_x(tasks), self._zgen, num_samples)

    def _observe(self, tasks: np.ndarray, risks: np.ndarray) -> np.ndarray:
        model_x = self._model_x(tasks)
        if self.track_pearson and tasks.shape[0] >= 2 and self.num_updates > 0:
            predicted = self.model.predict_mean(model_x, self._zgen)
            self.stats["pearson"] = pearson(predicted, risks)
        self.stats.update(self.model.update(model_x, risks, self._zgen))
        return np.ones(tasks.shape[0])

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["risk_model"] = self.model.state_dict()
        state["zgen"] = self._zgen.get_state()
        state["pool_size"] = self.pool_size
        return state

    def _validate_state(self, state: dict[str, Any]) -> None:
        super()._validate_state(state)
        if state.get("pool_size") != self.pool_size:
            raise InputDataError(
                f"`state['pool_size']` must equal this sampler's pool_size {self.pool_size}; got "
                f"{state.get('pool_size')!r}"
            )

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._validate_state(state)
        zgen = state.get("zgen")
        if not isinstance(zgen, torch.Tensor) or zgen.dtype != torch.uint8 or (
                zgen.shape != self._zgen.get_state().shape):
            raise InputDataError("`state['zgen']` must be a torch generator state (uint8 "
                                 f"tensor of shape {tuple(self._zgen.get_state().shape)})")
        if "risk_model" not in state:
            raise InputDataError("`state` of a model-based sampler must hold 'risk_model'")
        self.model.load_state_dict(state["risk_model"])  # validates before it changes anything
        super().load_state_dict(state)
        self._zgen.set_state(zgen)


class MPTS(ModelBasedSampler):
    """Model Predictive Task Sampling: UCB `gamma0*mean + gamma1*std` over `num_samples` draws,
    top-B of a pool of `pool_ratio * B` (Wang et al. 2025). Defaults: the sinusoid settings."""

    name = "mpts"

    def __init__(self, space: TaskSpace, batch_size: int, *, seed: SeedLike = None,
                 gamma0: float = 1.0, gamma1: float = 3.0, num_samples: int = 20,
                 pool_ratio: float = 2.0, **options: Any) -> None:
        super().__init__(space, batch_size, seed=seed, pool_ratio=pool_ratio,
                         acquisition=UpperConfidenceBound(gamma0, gamma1, num_samples),
                         selector=TopK(), **options)


# the default selection: min-distance greedy on the draw's ranks, gamma 0.5. The sum-of-distances
# greedy with gamma 2 (the default until 2026-12-17) pinned batches to the box's corners and
# edges, and on the 20000-iteration sinusoid ended worse than uniform sampling; gamma 1 did as
# well there but gave up a third of the gain on the landscape suite (docs/results/sinusoid.md,
# docs/results/landscapes.md)
DEFAULT_GAMMA = 0.5
# finite pools (rows or ids, with features or without) default to no distance term: their
# default risk model is per-item, whose posteriors do not follow the feature geometry the
# distance term spreads over. On the landscape suite's pool family (random-feature prior) gamma
# 0 beat 0.25 at every budget and batch size (B = 16: -28.7 / -32.3 / -27.5 % against ERM at 50 /
# 200 / 1000 updates, against -25.2 / -30.0 / -25.2 %; B = 8 at 50 updates -23.5 against -10.7 %;
# docs/results/landscapes.md, fifteenth session); gamma 0.5 had lost to 0.25 there before. Boxes
# keep 0.5: the sinusoid rules out 0.25 and 0.35 there (docs/results/sinusoid.md).
FINITE_POOL_GAMMA = 0.0
DEFAULT_OBJECTIVE = "min"


def is_featureless(space: TaskSpace) -> bool:
    """Ids without features: no geometry for a distance (or a kernel) to mean anything."""
    return isinstance(space, IndexedSpace) and not space.has_features


def is_finite_pool(space: TaskSpace) -> bool:
    """Rows or ids (with or without features): every candidate can be enumerated."""
    return isinstance(space, (FiniteSpace, IndexedSpace))


def default_gamma(space: TaskSpace, gamma: float | None, default: float = DEFAULT_GAMMA
                  ) -> float:
    """`gamma`, or `default`, except 0 for a featureless space (`is_featureless`)."""
    if gamma is not None:
        return gamma
    return 0.0 if is_featureless(space) else default


def diversity_gamma(space: TaskSpace, gamma: float | None) -> float:
    """PDTS's (and MPTS+D's) gamma: `gamma`, or `FINITE_POOL_GAMMA` (0) for finite pools, with
    features or without, `DEFAULT_GAMMA` for boxes. With gamma 0 the greedy takes the top `B`
    of the posterior draw, so MPTS+D on a finite pool is MPTS unless `gamma` is given."""
    return default_gamma(space, gamma,
                         FINITE_POOL_GAMMA if is_finite_pool(space) else DEFAULT_GAMMA)


class PDTS(ModelBasedSampler):
    """Posterior and Diversity Synergized Task Sampling: one joint posterior draw scores a pool of
    `pool_ratio * B` candidates; the batch is the diversity-regularised greedy subset.

    Defaults: pool 64 B; the min-distance greedy (the authors' DR rule: each pick maximises
    half its score plus gamma times its distance to the nearest task already picked) with
    distances on the unit cube, on the draw's *ranks* in the pool (`score_transform="rank"`) and
    gamma = 0.5, so the balance between "hard" and "diverse" is the same for every risk model and
    label scale (docs/results/sinusoid.md, landscapes.md). The nearest-pick distance spreads a
    batch over the hard region instead of pinning it to its extremes, as the sum of distances
    does. Finite pools get gamma = 0 (`diversity_gamma`): one posterior per item, whose draws
    are not smooth in the features, and the landscape suite's pool families gain more from the
    draw's top B than from spreading it. The authors' own
    selections are `objective="sum", score_transform="none", gamma=1` with raw distances
    (sinusoid) and `objective="min", score_transform="none"` (DR).
    """

    name = "pdts"

    def __init__(self, space: TaskSpace, batch_size: int, *, seed: SeedLike = None,
                 gamma: float | None = None, objective: str = DEFAULT_OBJECTIVE,
                 distance_coords: str = "unit", score_scale: float = 0.5,
                 top_fraction: float | None = None, score_transform: str = "rank",
                 pool_ratio: float = 64.0, **options: Any) -> None:
        super().__init__(space, batch_size, seed=seed, pool_ratio=pool_ratio,
                         acquisition=PosteriorSampling(),
                         selector=Diverse(diversity_gamma(space, gamma), objective=objective,
                                          coords=distance_coords, score_scale=score_scale,
                                          top_fraction=top_fraction,
                                          score_transform=score_transform),
                         **options)


class MPTSPlusP(ModelBasedSampler):
    """Ablation MPTS+P: MPTS with UCB replaced by posterior sampling (no diversity)."""

    name = "mpts+p"

    def __init__(self, space: TaskSpace, batch_size: int, *, seed: SeedLike = None,
                 pool_ratio: float = 64.0, **options: Any) -> None:
        super().__init__(space, batch_size, seed=seed, pool_ratio=pool_ratio,
                         acquisition=PosteriorSampling(), selector=TopK(), **options)


class MPTSPlusD(ModelBasedSampler):
    """Ablation MPTS+D: MPTS's UCB with PDTS's diversity-regularised selection."""

    name = "mpts+d"

    def __init__(self, space: TaskSpace, batch_size: int, *, seed: SeedLike = None,
                 gamma0: float = 1.0, gamma1: float = 3.0, num_samples: int = 20,
                 gamma: float | None = None, objective: str = DEFAULT_OBJECTIVE,
                 distance_coords: str = "unit", score_scale: float = 0.5,
                 top_fraction: float | None = None, score_transform: str = "rank",
                 pool_ratio: float = 64.0, **options: Any) -> None:
        super().__init__(space, batch_size, seed=seed, pool_ratio=pool_ratio,
                         acquisition=UpperConfidenceBound(gamma0, gamma1, num_samples),
                         selector=Diverse(diversity_gamma(space, gamma), objective=objective,
                                          coords=distance_coords, score_scale=score_scale,
                                          top_fraction=top_fraction,
                                          score_transform=score_transform),
                         **options)


def default_risk_model(space: TaskSpace) -> str:
    """The risk model of samplers built without `risk_model=` or `risk_learner=`.

    Chosen on the landscape suite (docs/results/landscapes.md): random-feature BLR with
    forgetting for continuous spaces; per-item posteriors with a feature prior for finite
    pools, where neighbouring rows need not share difficulty (its settings:
    `default_risk_model_settings`).
    """
    return "per_item" if is_finite_pool(space) else "random_features"


def default_risk_model_settings(space: TaskSpace) -> dict[str, Any]:
    """Settings of `default_risk_model(space)` beyond its own defaults.

    Finite pools with features shrink each item toward the continuous spaces' default model on
    the feature rows (`prior_model="random_features"`) rather than toward a linear regression,
    which cannot follow a hard region inside the feature space: on the landscape suite's pool
    family -25.6 / -30.5 / -25.6 % against ERM at 50 / 200 / 1000 updates, against -20.5 /
    -30.3 / -25.5 % with the linear prior (docs/results/landscapes.md). Ids without features
    keep the linear prior: their one coordinate, the id, has no geometry for a kernel to fit.
    """
    if is_finite_pool(space) and not is_featureless(space):
        return {"prior_model": "random_features"}
    return {}


def _build_model(space: TaskSpace, risk_model: Any, settings: dict[str, Any] | None,
                 risk_learner: Any, seed: np.random.SeedSequence) -> RiskModel:
    dim = space.feature_dim
    if risk_learner is not None:
        if risk_model not in (None, "neural_process"):
            raise InputDataError("`risk_learner` configures the neural process; got it together "
                                 f"with risk_model={risk_model!r}")
        if isinstance(risk_learner, RiskLearnerConfig):
            risk_learner = risk_learner.to_dict()
        elif not isinstance(risk_learner, dict):
            raise InputDataError(
                "`risk_learner` must be a RiskLearnerConfig or a dict of its fields; got "
                f"{type(risk_learner).__name__}"
            )
        return make_risk_model("neural_process", dim, seed=seed,
                               **{**risk_learner, **(settings or {})})
    if isinstance(risk_model, RiskModel):
        if settings:
            raise InputDataError("`risk_model_settings` apply to a risk model given by name; "
                                 f"got an instance of {type(risk_model).__name__}")
        if risk_model.dim != dim:
            raise InputDataError(f"`risk_model` must be built for this space's dimension {dim}; "
                                 f"got a model of dimension {risk_model.dim}")
        return risk_model
    if settings is not None and not isinstance(settings, dict):
        raise InputDataError(f"`risk_model_settings` must be a dict; got "
                             f"{type(settings).__name__}")
    if risk_model is None:
        risk_model = default_risk_model(space)
        settings = {**default_risk_model_settings(space), **(settings or {})}
    if not isinstance(risk_model, str):
        raise InputDataError("`risk_model` must be a name from pdts.available_risk_models() or "
                             f"a RiskModel instance; got {type(risk_model).__name__}")
    return make_risk_model(risk_model, dim, seed=seed, **(settings or {}))
