"""Model-free baselines: ERM (uniform), stratified ERM, DRM (CVaR over a doubled batch), GDRM
(softmax weights)."""

from __future__ import annotations

import math

import numpy as np

from pdts.errors import check_real
from pdts.samplers.base import TaskSampler
from pdts.seeding import SeedLike
from pdts.spaces import Box, TaskSpace


class ERM(TaskSampler):
    """Empirical risk minimisation: `B` tasks i.i.d. from the prior, weight 1 each.

    `update` accepts any batch and returns ones.
    """

    name = "erm"

    def _propose(self) -> np.ndarray:
        return self.space.sample(self.batch_size, self._rng)

    def _observe(self, tasks: np.ndarray, risks: np.ndarray) -> np.ndarray:
        return np.ones(tasks.shape[0])


class StratifiedERM(ERM):
    """ERM with stratified batches: each batch is a Latin hypercube of `B` tasks in a `Box`
    (every coordinate's range cut into `B` equal strata, one task in each, at a uniform position
    within it), or `B` distinct tasks of a finite space. Every task is still uniform on its own,
    so the training distribution is ERM's; only the batch's gaps and clumps go.

    The control for a diversity-regularised sampler: on a low-dimensional space PDTS's greedy
    spreads a batch almost evenly whatever the risk model says, and this separates that effect
    from the risk model's. `update` accepts any batch and returns ones.
    """

    name = "stratified"

    def _propose(self) -> np.ndarray:
        if isinstance(self.space, Box):
            # a Latin hypercube by hand: scipy's `qmc.LatinHypercube(rng=...)` spawns child
            # generators, whose spawn counter a restored `bit_generator.state` does not rewind,
            # so a resumed sampler would draw other batches
            b, d = self.batch_size, self.space.dim
            strata = self._rng.permuted(np.tile(np.arange(b), (d, 1)), axis=1).T  # b x d
            return self.space.from_unit((strata + self._rng.random((b, d))) / b)
        tasks = self.space.sample_pool(self.batch_size, self._rng)  # without replacement
        if tasks.shape[0] < self.batch_size:  # fewer tasks than the batch: repeat uniformly
            extra = self.space.sample(self.batch_size - tasks.shape[0], self._rng)
            tasks = np.concatenate([tasks, extra])
        return tasks


class DRM(TaskSampler):
    """Distributionally robust (CVaR_alpha) training: evaluate `B / (1 - alpha)` uniform tasks and
    train on the worst `B` only.

    It asks for `ceil(B / (1 - alpha))` evaluations per iteration (2B at the default alpha = 0.5).
    `update` on a batch of any size `n` keeps the worst `round(n * B / evaluations_per_sample)`
    tasks (at least one): exactly `B` for a full batch; ties go to the earlier task.
    """

    name = "drm"
    returns_weights = True

    def __init__(
        self, space: TaskSpace, batch_size: int, *, seed: SeedLike = None, alpha: float = 0.5
    ) -> None:
        super().__init__(space, batch_size, seed=seed)
        self.alpha = check_real(alpha, "alpha", low=0.0, high=1.0, high_open=True)

    @property
    def evaluations_per_sample(self) -> int:
        return math.ceil(self.batch_size / (1.0 - self.alpha) - 1e-9)

    def _propose(self) -> np.ndarray:
        return self.space.sample(self.evaluations_per_sample, self._rng)

    def _observe(self, tasks: np.ndarray, risks: np.ndarray) -> np.ndarray:
        n = tasks.shape[0]
        keep = max(1, min(n, round(n * self.batch_size / self.evaluations_per_sample)))
        worst = np.argsort(-risks, kind="stable")[:keep]
        weights = np.zeros(n)
        weights[worst] = 1.0
        return weights


class GDRM(TaskSampler):
    """Group-DRO-style reweighting: `B` uniform tasks, weights `n * softmax(eta * risk)`.

    The weights average 1, so `eta = 0` is ERM. Computed per batch, for any batch size. The
    authors use eta = 0.001 (sinusoid, Meta-RL) and 0.01 (DR, there with the wrong sign).
    """

    name = "gdrm"
    returns_weights = True

    def __init__(
        self, space: TaskSpace, batch_size: int, *, seed: SeedLike = None, eta: float = 1.0
    ) -> None:
        super().__init__(space, batch_size, seed=seed)
        self.eta = check_real(eta, "eta")

    def _propose(self) -> np.ndarray:
        return self.space.sample(self.batch_size, self._rng)

    def _observe(self, tasks: np.ndarray, risks: np.ndarray) -> np.ndarray:
        # shift by the risk that gets the largest logit *before* scaling: eta * risk itself may
        # overflow, while eta * (risk - best) is <= 0 and at worst -inf (weight 0)
        best = risks.max() if self.eta >= 0 else risks.min()
        with np.errstate(over="ignore"):
            logits = self.eta * (risks - best)
        weights = np.exp(logits)
        return tasks.shape[0] * weights / weights.sum()
