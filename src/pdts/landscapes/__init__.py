"""Synthetic task landscapes: a yardstick for task samplers on problems nobody tuned them for.

A family (`families.py`) is a task space, a base risk and a noise model; a simulated learner
(`learner.py`) lowers the risk around every task it trains on; `run_landscape` (`harness.py`) runs
any sampler through the public API and measures the final worst-case risk, how hard its picks
were and how well its risk model tracks the truth. `benchmarks/landscapes.py` runs the grid.
"""

from pdts.landscapes.families import Family, available_families, get_family
from pdts.landscapes.harness import run_landscape
from pdts.landscapes.learner import SimulatedLearner, calibrated_eta
from pdts.landscapes.noise import Noise

__all__ = ["Family", "Noise", "SimulatedLearner", "available_families", "calibrated_eta",
           "get_family", "run_landscape"]
