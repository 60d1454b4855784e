"""Risk models: posteriors over the risk of every task, learned from evaluated (task, risk) pairs.

`make_risk_model("gp", dim, seed=0, window=128)` builds one by name; `available_risk_models()`
lists the names. Every model implements `pdts.risk_models.base.RiskModel`; to add one, subclass
it and register the class here (docs/risk-models.md walks through an example).
"""

from __future__ import annotations

import inspect
from typing import Any

from pdts.errors import UnknownNameError
from pdts.risk_models.adaptive_memory import AdaptiveMemory
from pdts.risk_models.base import RiskModel
from pdts.risk_models.ensemble import DeepEnsemble
from pdts.risk_models.gp import GaussianProcess
from pdts.risk_models.neural_process import RiskLearner, RiskLearnerConfig
from pdts.risk_models.per_item import PerItemModel
from pdts.risk_models.random_features import RandomFeatureModel
from pdts.seeding import SeedLike, seed_sequence, torch_generator

RISK_MODELS: dict[str, type[RiskModel]] = {
    cls.name: cls for cls in (RiskLearner, GaussianProcess, RandomFeatureModel, DeepEnsemble,
                              PerItemModel, AdaptiveMemory)
}


def available_risk_models() -> list[str]:
    """Names accepted by `make_risk_model` and by samplers' `risk_model=`."""
    return list(RISK_MODELS)


def risk_model_settings(name: str) -> dict[str, Any]:
    """The settings `name` accepts, with their defaults."""
    cls = _lookup(name)
    if cls is RiskLearner:
        return RiskLearnerConfig().to_dict()
    params = inspect.signature(cls.__init__).parameters.values()
    return {p.name: p.default for p in params if p.kind is p.KEYWORD_ONLY and p.name != "seed"}


def make_risk_model(name: str, dim: int, *, seed: SeedLike = None, **settings: Any) -> RiskModel:
    """Build the risk model registered as `name` for `dim`-d inputs.

    Raises:
        UnknownNameError: for an unknown name or setting (the message lists valid ones).
    """
    cls = _lookup(name)
    known = risk_model_settings(name)
    unknown = sorted(set(settings) - set(known))
    if unknown:
        raise UnknownNameError(f"settings for risk model {name!r} must be among "
                               f"{sorted(known)}; got unknown {unknown}")
    if cls is RiskLearner:
        return RiskLearner(dim, RiskLearnerConfig(**settings),
                           torch_generator(seed_sequence(seed)))
    return cls(dim, seed=seed, **settings)


def _lookup(name: str) -> type[RiskModel]:
    if name not in RISK_MODELS:
        raise UnknownNameError(f"`risk_model` must be one of {available_risk_models()}; got "
                               f"{name!r}")
    return RISK_MODELS[name]


__all__ = ["AdaptiveMemory", "DeepEnsemble", "GaussianProcess", "PerItemModel", "RISK_MODELS", "RandomFeatureModel", "RiskLearner",
           "RiskLearnerConfig", "RiskModel", "available_risk_models", "make_risk_model",
           "risk_model_settings"]
