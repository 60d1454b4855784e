"""Deprecated alias: the neural process now lives in `pdts.risk_models.neural_process`."""

from pdts.risk_models.neural_process import (  # noqa: F401
    LABEL_NORMS, RECONSTRUCTIONS, NeuralProcess, RiskLearner, RiskLearnerConfig,
)
