"""Cholesky factor and solves shared by the kernel fit, the GP and the random-feature model.

LAPACK's `potrf` / `potrs` / `trtrs` / `potri` directly: the first three are the routines
`scipy.linalg.cholesky`, `cho_solve` and `solve_triangular` call, so the results are bit-identical
to theirs, without the wrappers' per-call checks (a fifth of a 128 x 128 factorisation, paid every
sampler step); scipy has no wrapper for the fourth (an inverse from a Cholesky factor).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from pdts.errors import InputDataError


def try_cholesky(matrix: np.ndarray) -> np.ndarray | None:
    """Lower Cholesky factor (upper triangle zeroed), or None if `matrix` is not positive
    definite."""
    chol, info = lapack.dpotrf(matrix, lower=1, clean=1)
    if info < 0:
        raise ValueError(f"LAPACK potrf: illegal value in argument {-info}")
    return chol if info == 0 else None


def cholesky(matrix: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor, adding jitter until the factorisation succeeds."""
    jitter = 1e-8 * float(np.mean(np.diag(matrix)))
    for _ in range(8):
        chol = try_cholesky(matrix)
        if chol is not None:
            return chol
        matrix = matrix + jitter * np.eye(len(matrix))
        jitter *= 10
    raise InputDataError("the GP kernel matrix is not positive definite even with jitter")


def solve_cholesky(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """`(L L^T)^-1 rhs` for the lower Cholesky factor `L`."""
    out, info = lapack.dpotrs(chol, rhs, lower=1)
    if info != 0:
        raise ValueError(f"LAPACK potrs: illegal value in argument {-info}")
    return out


def inverse_from_cholesky(chol: np.ndarray) -> np.ndarray:
    """`(L L^T)^-1` (both triangles) for the lower Cholesky factor `L`."""
    inv, info = lapack.dpotri(chol, lower=1)
    if info != 0:
        raise ValueError(f"LAPACK potri failed (info {info})")
    inv = np.tril(inv)  # potri fills only the lower triangle
    inv += np.tril(inv, -1).T
    return inv


def solve_lower(chol: np.ndarray, rhs: np.ndarray, trans: int = 0) -> np.ndarray:
    """`L^-1 rhs` (or `L^-T rhs` with `trans=1`) for lower-triangular `L` with a nonzero
    diagonal (a Cholesky factor)."""
    out, info = lapack.dtrtrs(chol, rhs, lower=1, trans=trans)
    if info != 0:
        raise ValueError(f"LAPACK trtrs failed (info {info})")
    return out
