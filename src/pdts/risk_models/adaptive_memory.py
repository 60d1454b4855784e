"""Random-feature models with different memories; the posterior comes from the one that has
predicted the latest batches best.

A learner's risks drift, and how fast is the problem's: on the landscape suite's stationary
noisy families a long memory wins, while on LunarLander [8, 20] the hard end of the range turns
over during training, and only a short one predicts the next batch
(docs/results/landscapes.md, docs/results/dr.md). This model runs one `RandomFeatureModel` per
half-life, all on the same random basis and seed, and before each update scores each by the
Pearson correlation of its posterior mean with the batch's realised risks (what PDTS's ranking
needs: the correlation ignores each model's own label standardisation). Scores are averaged
with weights that halve every `score_half_life` updates; `sample` and `predict` use the best
model so far (the first listed until a scored batch ranks another one higher).

Cost: every update trains each model and factors each one's posterior once, so it is
`len(half_lives)` times the random-feature model's update; a draw costs what one model's does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pdts.errors import InputDataError, check_positive_int
from pdts.metrics import pearson
from pdts.risk_models.base import RiskModel
from pdts.risk_models.random_features import RandomFeatureModel
from pdts.seeding import SeedLike, copy_sequence, seed_sequence


class AdaptiveMemory(RiskModel):
    """`RandomFeatureModel`s that differ only in `half_life`, selected online.

    Args:
        dim: input dimension.
        half_lives: the memories to choose from (evaluations; 0: never forget), at least one;
            the first is used until the scores tell them apart.
        score_half_life: updates after which a batch's weight in a model's score has halved.
        num_features: random features of every model.
        seed: seeds the (shared) random basis.
    """

    name = "adaptive_memory"

    def __init__(self, dim: int, *, half_lives: list[float] | tuple[float, ...] = (256.0, 64.0,
                                                                                    1024.0),
                 score_half_life: float = 8.0, num_features: int = 128,
                 seed: SeedLike = None) -> None:
        super().__init__(check_positive_int(dim, "dim"))
        if (not isinstance(half_lives, (list, tuple)) or not half_lives or not all(
                isinstance(h, (int, float)) and not isinstance(h, bool) and h >= 0
                for h in half_lives)):
            raise InputDataError("`half_lives` must be a non-empty list of numbers >= 0; got "
                                 f"{half_lives!r}")
        if not isinstance(score_half_life, (int, float)) or not score_half_life > 0:
            raise InputDataError(f"`score_half_life` must be a number > 0; got "
                                 f"{score_half_life!r}")
        self.half_lives = [float(h) for h in half_lives]
        self.score_half_life = float(score_half_life)
        self.num_features = check_positive_int(num_features, "num_features")
        root = seed_sequence(seed)
        # each model gets a copy of the same sequence, so each spawns the same basis
        self.models = [RandomFeatureModel(dim, num_features=self.num_features, half_life=h,
                                          seed=copy_sequence(root)) for h in self.half_lives]
        self.scores = np.zeros(len(self.models))
        self.scored = 0  # batches whose correlation every model could be scored on
        self.active = 0

    def settings(self) -> dict[str, Any]:
        return {"half_lives": self.half_lives, "score_half_life": self.score_half_life,
                "num_features": self.num_features}

    def update(self, x, risks, generator):
        self.num_updates += 1
        risks = np.asarray(risks, dtype=np.float64)
        if self.models[0].s_1 > 0.0 and len(risks) > 1 and np.std(risks) > 0:
            values = np.array([pearson(m.predict_mean(x, generator), risks)
                               for m in self.models])
            if np.all(np.isfinite(values)):
                keep = 0.5 ** (1.0 / self.score_half_life)
                self.scores = keep * self.scores + (1.0 - keep) * values
                self.scored += 1
                # argmax takes the first of equal scores, so a tie keeps the listed order
                self.active = int(np.argmax(self.scores))
        outs = [model.update(x, risks, generator) for model in self.models]
        return {**outs[self.active], "half_life": self.half_lives[self.active]}

    @property
    def current(self) -> RandomFeatureModel:
        return self.models[self.active]

    def sample(self, x, num_samples, generator):
        return self.current.sample(x, num_samples, generator)

    def predict(self, x, generator=None, num_samples=20):
        return self.current.predict(x, generator, num_samples)

    def predict_mean(self, x, generator=None):
        return self.current.predict_mean(x, generator)

    # ---------------------------------------------------------------- state
    def state_dict(self):
        return {"model": self.name, "settings": self.settings(), "dim": self.dim,
                "num_updates": self.num_updates, "scores": self.scores.copy(),
                "scored": self.scored, "active": self.active,
                "models": [m.state_dict() for m in self.models]}

    def load_state_dict(self, state):
        self._check_state(state, ("dim", "num_updates", "scores", "scored", "active", "models"))
        k = len(self.models)
        scores = np.asarray(state["scores"], dtype=np.float64)
        active = state["active"]
        if (state["dim"] != self.dim or scores.shape != (k,) or not isinstance(state["models"],
                                                                                 list)
                or len(state["models"]) != k or not isinstance(active, (int, np.integer))
                or not 0 <= active < k):
            raise InputDataError(f"`state` must come from a {self.dim}-d {self.name} model with "
                                 f"{k} memories")
        # load into fresh models first, so that a bad sub-state leaves this one intact
        # (seed 0: the basis is replaced by the state's, so no entropy is drawn for it)
        fresh = [RandomFeatureModel(self.dim, num_features=self.num_features, half_life=h,
                                    seed=0) for h in self.half_lives]
        for model, sub in zip(fresh, state["models"]):
            model.load_state_dict(sub)
        self.models, self.scores = fresh, scores
        self.num_updates, self.scored = int(state["num_updates"]), int(state["scored"])
        self.active = int(active)
