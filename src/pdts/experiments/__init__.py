"""Experiments: the one training/evaluation loop (`run`) and typed configs.

A benchmark is an `Experiment` plus a `RunConfig` subclass (see `pdts.benchmarks`); `run` owns
the schedule, logging, checkpoints, resume, timers, model selection and the result schema.
"""

from pdts.experiments.config import RunConfig, Section, setting
from pdts.experiments.runner import Evaluation, Experiment, Metric, Progress, Schedule, run
from pdts.experiments.summary import ALPHAS, summarise

__all__ = ["ALPHAS", "Evaluation", "Experiment", "Metric", "Progress", "RunConfig", "Schedule",
           "Section", "run", "setting", "summarise"]
