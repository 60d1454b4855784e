"""Per-item Gaussian posteriors over the current risk of each task in a large discrete pool.

PDTS scores its candidate pool with one joint draw of the risk posterior (Sec. 3.3, Eq. 7).
Over a finite table of tasks (levels, prompts, ...) that are evaluated again and again, a smooth
function of the identifiers blurs items that differ; this model keeps one posterior per item and
shrinks it toward a feature-based prior, so unseen and rarely seen items still score sensibly.
In standardised risk units,

    y_i = f(x_i) + delta_i,     f ~ Bayesian linear regression on features of x_i,
    delta_i ~ N(0, tau^2),      each evaluation of item i ~ N(y_i, sigma^2).

`sigma^2` (the evaluation noise) is pooled over repeated evaluations of the same item; `tau^2`
(what features do not explain) is the running squared error of the prior's predictions on new
batches, minus `sigma^2`. Every statistic forgets with a half-life counted in evaluations: the
learner improves on tasks it trains on, so an old risk says less about an item's risk today.
An item's own earlier evaluations also count `item_decay` times less each time it is evaluated
again: in a training loop every evaluated item is then trained on, so its earlier risks describe
a task the learner has since improved on, and an item picked again and again must not keep the
high mean of its first evaluations.
An item is identified by the bytes of its feature row; its statistics (weight, squared-weight,
mean, sum of squared deviations, last-seen counter) decay lazily when next touched, so an update
costs O(batch) and memory grows with the items seen, never with the pool.
"""

from __future__ import annotations

import math
from itertools import repeat
from typing import Any

import numpy as np
import torch

from pdts.errors import InputDataError, check_choice, check_positive_int
from pdts.errors import check_real
from pdts.risk_models._labels import merge_moments, winsorise
from pdts.risk_models.base import RiskModel, check_batch, check_rows, standard_normal
from pdts.seeding import SeedLike, copy_sequence, numpy_rng, seed_sequence

FEATURES = ("linear", "rff")
# columns of the per-item table: decayed weight, decayed squared weight, mean, sum of squared
# deviations (Welford, on the reference-scaled risk), evaluation counter when last seen
_W, _W2, _MEAN, _M2, _LAST = range(5)
# pseudo degrees of freedom behind `noise_prior` before any item has been evaluated twice
_NOISE_PRIOR_DOF = 2.0
_MIN_STD = 1e-12  # reference-scaled risks are O(1) at first, so this only guards division by 0


class PerItemModel(RiskModel):
    """One Gaussian posterior per item, shrunk toward a Bayesian linear regression on features.

    Args:
        dim: feature columns `d` of every row.
        half_life: evaluations after which an observation counts half (default 2000: about
            125 updates of a batch of 16. On the landscape suite's `items` family, where each
            item's own risk falls as it is trained on, 2000 beat 1000 at 200 and 1000 updates
            (-34.2 / -32.3 % against ERM, against -29.3 / -29.9 %, B = 16) and was level on the
            pool families; `item_decay` already discounts an item's own repeats, so the
            half-life only has to follow the drift of risks the learner has not touched).
        item_decay: when an item is evaluated again, its earlier evaluations' weight is
            multiplied by this (in [0, 1]; 1: repeats are averaged, only `half_life` forgets;
            0: an item's latest evaluation alone is its own estimate). Default 0.5: on the
            landscape suite's `items` family (per-item learning) -29.3 % against ERM at 200
            updates instead of -12.8 % with 1 (docs/results/landscapes.md).
        features: "linear" (the raw row plus a constant; works with no tuning) or "rff"
            (`num_features` random Fourier features of width `lengthscale`, plus a constant;
            scoring costs `n x num_features` cosines, so seconds for a million rows).
        num_features: random Fourier features (only with "rff").
        lengthscale: RBF lengthscale in feature units (only with "rff").
        weight_prior_std: prior std of each regression weight, in standardised risk units.
        noise_prior: evaluation-noise std assumed before repeats are seen (standardised units;
            worth two repeated evaluations).
        noise_floor: lower bound on the evaluation-noise std (standardised units).
        residual_floor: lower bound on `tau`, so no item is ever taken as fully explained by
            its features.
        clip: standardised labels are clipped to `[-clip, clip]`.
        prior_model: a RiskModel, or the name of one (`pdts.available_risk_models()`, built
            here for `dim`-d rows with `prior_settings` and a seed derived from `seed`), to use
            instead of the regression as `f` (it is updated with the same batches, and must
            predict on a standardised scale like this one). Samplers on finite pools with
            features default to `"random_features"`: a smooth feature prior, where the linear
            one cannot follow a hard region of the feature space.
        prior_settings: settings of a `prior_model` given by name.
        seed: seeds the random Fourier frequencies.
    """

    name = "per_item"

    def __init__(
        self, dim: int, *, half_life: float = 2000.0, item_decay: float = 0.5,
        features: str = "linear",
        num_features: int = 64, lengthscale: float = 0.25, weight_prior_std: float = 1.0,
        noise_prior: float = 0.5, noise_floor: float = 0.05, residual_floor: float = 0.05,
        clip: float = 5.0, prior_model: RiskModel | str | None = None,
        prior_settings: dict[str, Any] | None = None, seed: SeedLike = None,
    ) -> None:
        super().__init__(check_positive_int(dim, "dim"))
        self.half_life = check_real(half_life, "half_life", low=0, low_open=True)
        self.item_decay = check_real(item_decay, "item_decay", low=0, high=1)
        self.features = check_choice(features, "features", FEATURES)
        self.num_features = check_positive_int(num_features, "num_features")
        self.lengthscale = check_real(lengthscale, "lengthscale", low=0, low_open=True)
        self.weight_prior_std = check_real(weight_prior_std, "weight_prior_std", low=0,
                                           low_open=True)
        self.noise_prior = check_real(noise_prior, "noise_prior", low=0, low_open=True)
        self.noise_floor = check_real(noise_floor, "noise_floor", low=0)
        self.residual_floor = check_real(residual_floor, "residual_floor", low=0)
        self.clip = check_real(clip, "clip", low=0, low_open=True)
        root = seed_sequence(seed)
        if prior_settings is not None and not isinstance(prior_model, str):
            raise InputDataError("`prior_settings` apply to a `prior_model` given by name; got "
                                 f"prior_model={type(prior_model).__name__}")
        if prior_settings is not None and not isinstance(prior_settings, dict):
            raise InputDataError(f"`prior_settings` must be a dict or None; got "
                                 f"{type(prior_settings).__name__}")
        if isinstance(prior_model, str):
            # by name, so that a sampler's settings (and a run's JSON config) can choose it;
            # imported here because the registry imports this module
            from pdts.risk_models import make_risk_model
            if prior_model == self.name:
                raise InputDataError(f"`prior_model` must be another model than {self.name!r}")
            # the next child of `root`, spawned from a copy so that a caller's SeedSequence is
            # left as it was
            child = copy_sequence(root).spawn(1)[0]
            prior_model = make_risk_model(prior_model, dim, seed=child, **(prior_settings or {}))
        if prior_model is not None and not isinstance(prior_model, RiskModel):
            raise InputDataError(f"`prior_model` must be a RiskModel, a risk model's name or "
                                 f"None; got {type(prior_model).__name__}")
        if prior_model is not None and prior_model.dim != dim:
            raise InputDataError(f"`prior_model` must take {dim}-d rows; got one for "
                                 f"{prior_model.dim}-d rows")
        self.prior_model = prior_model
        if self.features == "rff":
            rng = numpy_rng(root)
            self._omega = rng.standard_normal((dim, self.num_features)) / self.lengthscale
            self._phase = rng.uniform(0.0, 2 * math.pi, self.num_features)
        else:
            self._omega = np.zeros((dim, 0))
            self._phase = np.zeros(0)
        p = self._num_basis()
        self._evaluations = 0.0       # the forgetting clock
        self._ref = np.array([0.0, 1.0])  # offset and scale fixed by the first batch
        self._label = np.zeros(3)     # decayed weight, mean, M2 of the reference-scaled risks
        self._noise = np.zeros(2)     # pooled within-item sum of squares and degrees of freedom
        self._resid = np.zeros(2)     # decayed weight and sum of squared prior errors
        self._gram = np.zeros((p, p))  # decayed Phi^T Phi
        self._moment = np.zeros(p)     # decayed Phi^T r (reference-scaled risks)
        self._rows = np.zeros((0, dim))
        self._stats = np.zeros((0, 5))
        self._size = 0
        self._index: dict[bytes, int] = {}

    # ------------------------------------------------------------------ public interface
    def settings(self) -> dict[str, Any]:
        prior = None if self.prior_model is None else {
            "name": self.prior_model.name, "settings": self.prior_model.settings()}
        return {"half_life": self.half_life, "item_decay": self.item_decay,
                "features": self.features,
                "num_features": self.num_features, "lengthscale": self.lengthscale,
                "weight_prior_std": self.weight_prior_std, "noise_prior": self.noise_prior,
                "noise_floor": self.noise_floor, "residual_floor": self.residual_floor,
                "clip": self.clip, "prior_model": prior}

    @property
    def num_items(self) -> int:
        """Distinct items evaluated so far."""
        return self._size

    def update(self, x: np.ndarray, risks: np.ndarray, generator: torch.Generator
               ) -> dict[str, float]:
        x, risks = check_batch(x, risks, self.dim)
        x = _canonical(x)
        n = x.shape[0]
        decay = 0.5 ** (n / self.half_life)
        self._label[[0, 2]] *= decay
        self._noise *= decay
        self._resid *= decay
        self._gram *= decay
        self._moment *= decay
        if self._evaluations == 0:
            self._ref = _reference(risks)
        scaled = self._winsorise((risks - self._ref[0]) / self._ref[1])
        self._label = merge_moments(self._label, scaled)
        labels = self._standardise(scaled)
        # the prior's error on evaluations it has not seen yet estimates tau^2 + sigma^2
        prior_mean = self._prior_mean(x, generator)
        self._resid += (n, float(np.sum((labels - prior_mean) ** 2)))
        if self.prior_model is not None:
            self.prior_model.update(x, risks, generator)
        phi = self._basis(x)
        self._gram += phi.T @ phi
        self._moment += phi.T @ scaled
        self._evaluations += n
        self._observe(x, scaled)
        self.num_updates += 1
        noise_var, tau2 = self._variances()
        return {"noise_std": math.sqrt(noise_var), "residual_std": math.sqrt(tau2),
                "items": float(self._size)}

    def sample(self, x: np.ndarray, num_samples: int, generator: torch.Generator) -> torch.Tensor:
        """Joint draws: `f` is one function per row of the result (a draw of the regression
        weights, so unseen items that share features are correlated); each item's own part is
        an independent normal keyed by its row, so a row repeated in `x` gets one value."""
        num_samples = check_positive_int(num_samples, "num_samples")
        x = self._check_x(x)
        if self.prior_model is not None:
            f = self.prior_model.sample(x, num_samples, generator).double().numpy()
        else:
            f = self._prior_draws(x, num_samples, generator)
        shrink, item_mean, item_std = self._items(x)
        keys = torch.randint(-2**63, 2**63 - 1, (num_samples,), generator=generator,
                             dtype=torch.int64).numpy().view(np.uint64)
        noise = _keyed_normals(_row_hashes(x), keys)
        return torch.from_numpy((1 - shrink) * f + shrink * item_mean + item_std * noise)

    def predict(self, x: np.ndarray, generator: torch.Generator, num_samples: int = 20
                ) -> tuple[np.ndarray, np.ndarray]:
        """Closed form for the regression prior; a `prior_model` is asked for its own."""
        x = self._check_x(x)
        if self.prior_model is not None:
            f_mean, f_std = self.prior_model.predict(x, generator, num_samples)
            f_var = f_std ** 2
        else:
            phi = self._basis(x)
            weights, chol = self._posterior()
            f_mean = phi @ weights
            f_var = np.sum(np.linalg.solve(chol, phi.T) ** 2, axis=0)
        shrink, item_mean, item_std = self._items(x)
        mean = (1 - shrink) * f_mean + shrink * item_mean
        return mean, np.sqrt((1 - shrink) ** 2 * f_var + item_std ** 2)

    def state_dict(self) -> dict[str, Any]:
        size = self._size
        return {
            "model": self.name, "settings": self.settings(), "num_updates": self.num_updates,
            "evaluations": self._evaluations,
            "scalars": torch.from_numpy(np.concatenate([self._ref, self._label, self._noise,
                                                        self._resid])),
            "gram": torch.from_numpy(self._gram.copy()),
            "moment": torch.from_numpy(self._moment.copy()),
            "omega": torch.from_numpy(self._omega.copy()),
            "phase": torch.from_numpy(self._phase.copy()),
            "rows": torch.from_numpy(self._rows[:size].copy()),
            "stats": torch.from_numpy(self._stats[:size].copy()),
            "prior_model": None if self.prior_model is None else self.prior_model.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._check_state(state, ("num_updates", "evaluations", "scalars", "gram", "moment",
                                  "omega", "phase", "rows", "stats", "prior_model"))
        p = self._num_basis()
        num_updates = check_positive_int(state["num_updates"], "state['num_updates']",
                                         minimum=0)
        evaluations = check_real(state["evaluations"], "state['evaluations']", low=0)
        scalars = _tensor(state, "scalars", (9,))
        gram = _tensor(state, "gram", (p, p))
        moment = _tensor(state, "moment", (p,))
        omega = _tensor(state, "omega", self._omega.shape)
        phase = _tensor(state, "phase", self._phase.shape)
        rows = _tensor(state, "rows", (None, self.dim))
        stats = _tensor(state, "stats", (rows.shape[0], 5))
        if scalars[1] <= 0 or np.any(scalars[[2, 4, 5, 6, 7, 8]] < 0):
            raise InputDataError("`state['scalars']` must hold a positive scale and "
                                 "non-negative weights and sums of squares")
        if np.any(stats[:, [_W, _W2, _M2]] < 0) or np.any(stats[:, _LAST] > evaluations):
            raise InputDataError("`state['stats']` must hold non-negative weights and sums of "
                                 "squares, last seen no later than `state['evaluations']`")
        keys = _row_keys(rows)
        index = dict(zip(keys, range(len(keys))))
        if len(index) != len(keys):
            raise InputDataError(f"`state['rows']` must hold distinct rows; got "
                                 f"{len(keys) - len(index)} repeated")
        if (self.prior_model is None) != (state["prior_model"] is None):
            raise InputDataError("`state['prior_model']` must be None exactly when this model "
                                 "has no prior model")
        if self.prior_model is not None:  # validates itself, intact on error
            self.prior_model.load_state_dict(state["prior_model"])
        self.num_updates, self._evaluations = num_updates, evaluations
        self._ref, self._label = scalars[0:2], scalars[2:5]
        self._noise, self._resid = scalars[5:7], scalars[7:9]
        self._gram, self._moment, self._omega, self._phase = gram, moment, omega, phase
        self._rows, self._stats, self._size, self._index = rows, stats, rows.shape[0], index

    # ------------------------------------------------------------------ internals
    def _check_x(self, x: Any) -> np.ndarray:
        return _canonical(check_rows(x, self.dim))

    def _num_basis(self) -> int:
        return 1 + (self.num_features if self.features == "rff" else self.dim)

    def _basis(self, x: np.ndarray, constant: bool = True) -> np.ndarray:
        if self.features == "rff":
            body = math.sqrt(2.0 / self.num_features) * np.cos(x @ self._omega + self._phase)
        else:
            body = x
        return np.concatenate([np.ones((x.shape[0], 1)), body], axis=1) if constant else body

    def _label_moments(self) -> tuple[float, float]:
        weight, mean, m2 = self._label
        return mean, max(math.sqrt(m2 / weight) if weight > 0 else 0.0, _MIN_STD)

    def _standardise(self, scaled: np.ndarray) -> np.ndarray:
        mean, std = self._label_moments()
        return np.clip((scaled - mean) / std, -self.clip, self.clip)

    def _winsorise(self, scaled: np.ndarray) -> np.ndarray:
        return winsorise(scaled, np.ones_like(scaled), self.clip, prior=self._label)[0]

    def _variances(self) -> tuple[float, float]:
        """Evaluation-noise variance `sigma^2` and item variance `tau^2`, standardised."""
        _, std = self._label_moments()
        ss, dof = self._noise
        noise = (ss / std ** 2 + _NOISE_PRIOR_DOF * self.noise_prior ** 2) / (
            dof + _NOISE_PRIOR_DOF)
        noise = max(noise, self.noise_floor ** 2)
        weight, sq = self._resid
        tau2 = sq / weight - noise if weight > 0 else 1.0
        return noise, max(tau2, self.residual_floor ** 2)

    def _posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """Regression weights' posterior mean and the Cholesky factor of its precision."""
        mean, std = self._label_moments()
        noise, tau2 = self._variances()
        obs_var = noise + tau2  # each evaluation scatters around f by both
        # labels are (r - mean) / std and the first basis column is the constant 1
        moment = (self._moment - mean * self._gram[:, 0]) / std
        precision = self._gram / obs_var + np.eye(self._gram.shape[0]) / self.weight_prior_std**2
        chol = np.linalg.cholesky(precision)
        weights = np.linalg.solve(chol.T, np.linalg.solve(chol, moment / obs_var))
        return weights, chol

    def _prior_mean(self, x: np.ndarray, generator: torch.Generator) -> np.ndarray:
        if self.prior_model is not None:
            return self.prior_model.predict(x, generator)[0]
        return self._basis(x) @ self._posterior()[0]

    def _prior_draws(self, x: np.ndarray, m: int, generator: torch.Generator) -> np.ndarray:
        weights, chol = self._posterior()
        eps = standard_normal((chol.shape[0], m), generator)
        draws = weights[:, None] + np.linalg.solve(chol.T, eps)  # p x m, cov = precision^-1
        # the constant column enters as an offset: no n x p copy of a million rows
        return (self._basis(x, constant=False) @ draws[1:] + draws[0]).T

    def _items(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per row: how far its draw moves from `f` to the item's own mean, that mean, and the
        std of the item's own part (`tau` for items never seen)."""
        noise, tau2 = self._variances()
        n = x.shape[0]
        if self._size == 0:
            return np.zeros(n), np.zeros(n), np.full(n, math.sqrt(tau2))
        found = np.fromiter(map(self._index.get, _row_keys(x), repeat(-1)), dtype=np.int64,
                            count=n)
        seen = np.flatnonzero(found >= 0)
        shrink, item_mean = np.zeros(n), np.zeros(n)
        precision = np.full(n, 1.0 / tau2)
        if seen.size:
            stats = self._stats[found[seen]]
            weight = stats[:, _W] * 0.5 ** ((self._evaluations - stats[:, _LAST]) / self.half_life)
            data_precision = weight / noise
            precision[seen] += data_precision
            shrink[seen] = data_precision / precision[seen]
            item_mean[seen] = self._standardise(stats[:, _MEAN])
        return shrink, item_mean, 1.0 / np.sqrt(precision)

    def _observe(self, x: np.ndarray, scaled: np.ndarray) -> None:
        """Fold a batch into the per-item table and the pooled noise totals (O(batch))."""
        now, index = self._evaluations, self._index
        for key, row, value in zip(_row_keys(x), x, scaled.tolist()):
            slot = index.get(key)
            if slot is None:
                slot = index[key] = self._append(row)
            w, w2, mean, m2, last = self._stats[slot].tolist()
            f = 0.5 ** ((now - last) / self.half_life)
            w, w2, m2 = w * f, w2 * f * f, m2 * f
            # the pooled totals already decayed this item's old share to `now`: swap it out
            old_m2, old_dof = m2, (w - w2 / w if w > 0 else 0.0)
            d = self.item_decay
            w, w2, m2 = w * d, w2 * d * d, m2 * d
            w += 1.0
            delta = value - mean
            mean += delta / w
            m2 += delta * (value - mean)
            w2 += 1.0
            self._noise += (m2 - old_m2, w - w2 / w - old_dof)
            self._stats[slot] = (w, w2, mean, m2, now)

    def _append(self, row: np.ndarray) -> int:
        if self._size == self._rows.shape[0]:
            capacity = max(1024, 2 * self._size)
            rows, stats = np.zeros((capacity, self.dim)), np.zeros((capacity, 5))
            rows[:self._size] = self._rows[:self._size]
            stats[:self._size] = self._stats[:self._size]
            self._rows, self._stats = rows, stats
        self._rows[self._size] = row
        self._stats[self._size] = 0.0
        self._size += 1
        return self._size - 1


def _canonical(x: np.ndarray) -> np.ndarray:
    # -0.0 and 0.0 are one feature value but different bytes
    return np.ascontiguousarray(x + 0.0)


def _reference(risks: np.ndarray) -> np.ndarray:
    """Offset and scale that make the first batch O(1), so later sums lose no precision."""
    offset = float(np.mean(risks))
    scale = float(np.std(risks))
    if not scale > 0:
        scale = abs(offset) if offset != 0 else 1.0
    return np.array([offset, scale])


def _row_keys(x: np.ndarray) -> list[bytes]:
    return np.ascontiguousarray(x).view(np.dtype((np.void, 8 * x.shape[1]))).ravel().tolist()


def _tensor(state: dict[str, Any], key: str, shape: tuple[int | None, ...]) -> np.ndarray:
    value = state[key]
    if not isinstance(value, torch.Tensor) or value.dtype != torch.float64:
        raise InputDataError(f"`state[{key!r}]` must be a float64 tensor; got "
                             f"{type(value).__name__} {getattr(value, 'dtype', '')}")
    array = value.detach().cpu().numpy().copy()
    if array.ndim != len(shape) or any(s is not None and a != s
                                       for a, s in zip(array.shape, shape)):
        raise InputDataError(f"`state[{key!r}]` must have shape {shape}; got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputDataError(f"`state[{key!r}]` must be finite")
    return array


_MIX1, _MIX2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(h: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser: a bijection on uint64 whose outputs pass BigCrush as a stream."""
    h = (h ^ (h >> np.uint64(30))) * _MIX1
    h = (h ^ (h >> np.uint64(27))) * _MIX2
    return h ^ (h >> np.uint64(31))


def _row_hashes(x: np.ndarray) -> np.ndarray:
    # a polynomial over the row's 64-bit words, then one full mix: d multiply-adds per row
    words = x.view(np.uint64)
    h = np.full(x.shape[0], _GOLDEN, dtype=np.uint64)
    for column in range(words.shape[1]):
        h = h * _MIX1 + words[:, column]
    return _mix(h)


def _keyed_normals(hashes: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """`len(keys) x n` standard normals, a pure function of (key, row hash): a repeated row gets
    the same value without a unique() pass over a million rows."""
    out = np.empty((keys.shape[0], hashes.shape[0]))
    scale = 2.0 ** -32
    for j, key in enumerate(keys):
        h = _mix(hashes ^ key)
        # two 32-bit uniforms in (0, 1) from one 64-bit hash, then Box-Muller
        u1 = ((h >> np.uint64(32)).astype(np.float64) + 0.5) * scale
        u2 = ((h & np.uint64(0xFFFFFFFF)).astype(np.float64) + 0.5) * scale
        out[j] = np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * math.pi * u2)
    return out
