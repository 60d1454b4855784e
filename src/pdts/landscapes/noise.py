"""Observation noise: what a sampler sees instead of the true risk of the tasks it evaluated.

Real risks are estimates (a query loss on a few points, the return of one episode), so every
landscape family reports `observed = true + noise`. The noise is additive and its scale is in
label units, so scaling a family's risks by `c` and its noise by `c` gives observations that are
exact multiples of the unscaled ones for the same random draws.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pdts.errors import InputDataError


@dataclass(frozen=True)
class Noise:
    """Additive observation noise.

    Attributes:
        kind: "gaussian" (N(0, scale^2)) or "student_t" (scale * t_df; df <= 2 has infinite
            variance: rare observations far from the truth, as with heavy-tailed returns).
        scale: standard deviation (gaussian) or scale (student_t), in label units.
        df: degrees of freedom of the Student-t.
    """

    kind: str = "gaussian"
    scale: float = 0.02
    df: float = 1.5

    def __post_init__(self) -> None:
        if self.kind not in ("gaussian", "student_t"):
            raise InputDataError(f"`kind` must be 'gaussian' or 'student_t'; got {self.kind!r}")
        if not self.scale >= 0:
            raise InputDataError(f"`scale` must be >= 0; got {self.scale!r}")
        if not self.df > 0:
            raise InputDataError(f"`df` must be > 0; got {self.df!r}")

    def __call__(self, risks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Observed risks for `n` true risks; consumes exactly `n` draws of `rng`."""
        if self.kind == "gaussian":
            draws = rng.standard_normal(risks.shape[0])
        else:
            draws = rng.standard_t(self.df, risks.shape[0])
        return risks + self.scale * draws

    def scaled(self, factor: float) -> Noise:
        """The same noise for risks multiplied by `factor`."""
        return replace(self, scale=self.scale * factor)

    def describe(self) -> str:
        if self.kind == "gaussian":
            return f"gaussian sd {self.scale:g}"
        return f"student-t df {self.df:g} scale {self.scale:g}"
