"""pdts: robust active task sampling (PDTS, MPTS and risk-averse baselines).

Pipeline: task space -> risk model -> posterior -> acquisition -> subset selection -> sampler.
Integrations (MAML, Gymnasium, Stable-Baselines3), benchmarks and the CLI live in subpackages and
are imported only when used.
"""

from pdts.acquisition import PosteriorMean, PosteriorSampling, UpperConfidenceBound
from pdts.errors import InputDataError, PDTSError, UnknownNameError
from pdts.metrics import cvar, pearson
from pdts.risk_models import (
    RiskLearner, RiskLearnerConfig, RiskModel, available_risk_models, make_risk_model,
)
from pdts.samplers import (
    DRM, ERM, GDRM, MPTS, PDTS, ModelBasedSampler, MPTSPlusD, MPTSPlusP, StratifiedERM,
    TaskSampler,
    available_samplers, make_sampler, sampler_settings,
)
from pdts.selection import Diverse, TopK, select_diverse, top_k
from pdts.spaces import Box, FiniteSpace, IndexedSpace, TaskSpace

__version__ = "0.1.0"

__all__ = [
    "Box", "DRM", "Diverse", "ERM", "FiniteSpace", "GDRM", "IndexedSpace", "InputDataError", "MPTS",
    "MPTSPlusD",
    "MPTSPlusP", "ModelBasedSampler", "PDTS", "PDTSError", "PosteriorMean", "PosteriorSampling",
    "RiskLearner", "RiskLearnerConfig", "RiskModel", "StratifiedERM", "available_risk_models",
    "make_risk_model", "TaskSampler", "TaskSpace", "TopK", "UnknownNameError",
    "UpperConfidenceBound", "available_samplers", "cvar", "make_sampler", "pearson",
    "sampler_settings", "select_diverse", "top_k",
]
