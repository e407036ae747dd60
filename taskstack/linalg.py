"""The joint mass matrix, validated and factored once: shared by the dynamics state and the engine."""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import lapack

from taskstack.errors import MassMatrixError, ShapeError
from taskstack.validation import as_array


def cholesky_and_inverse(G: np.ndarray) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """The lower Cholesky factor L of an SPD matrix G (k, k) and L⁻¹, both lower triangular, by
    LAPACK directly (dpotrf, dtrtri: a microsecond each at the sizes of a robot arm); (None, None)
    if G is not positive definite."""
    factor, info = lapack.dpotrf(G, lower=1, clean=1)
    if info != 0:
        return None, None
    inverse, info = lapack.dtrtri(factor, lower=1)
    if info != 0:
        return None, None
    return factor, inverse


class MassMatrix:
    """A symmetric positive definite joint mass matrix A (n, n), Cholesky-factored at construction.

    ``A = L Lᵀ`` with L lower triangular (``factor``); ``whitening`` is L⁻¹, formed once, so that
    ``solve(x) = L⁻ᵀ L⁻¹ x`` is two small products. Raises ShapeError, NonFiniteError or
    MassMatrixError (not symmetric, not positive definite).

    Args:
        matrix: A, (n, n).
        trusted: ``matrix`` is a float array of shape (n, n) that the caller will not change (a
            dynamics backend's fresh output): it is used as is, without a copy; symmetry and
            definiteness are still checked.
    """

    def __init__(self, matrix: ArrayLike, *, trusted: bool = False) -> None:
        if trusted and isinstance(matrix, np.ndarray):
            A = matrix
            if not np.isfinite(A).all():
                as_array("mass matrix A", A, (None, None))  # raises NonFiniteError
        else:
            A = np.array(as_array("mass matrix A", matrix, (None, None)))  # own copy
        n = A.shape[0]
        if A.shape != (n, n) or n == 0:
            raise ShapeError(f"mass matrix A must be square (n, n) with n >= 1, got {A.shape}")
        asymmetry = float(np.max(np.abs(A - A.T)))
        if asymmetry > 1e-9 * max(1.0, float(np.max(np.abs(A)))):
            raise MassMatrixError(
                f"mass matrix A must be symmetric; max |A − Aᵀ| = {asymmetry:.3g}"
            )
        factor, whitening = cholesky_and_inverse(A)
        if factor is None or whitening is None:  # both None together
            smallest = float(np.linalg.eigvalsh(A).min())
            raise MassMatrixError(
                f"mass matrix A must be positive definite; smallest eigenvalue {smallest:.3g}"
            )
        A.setflags(write=False)
        self.matrix = A
        self.factor = factor
        self.whitening = whitening

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.matrix.shape[0]

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """A⁻¹ rhs for rhs of shape (n,) or (n, k)."""
        return self.whitening.T @ (self.whitening @ rhs)

    @functools.cached_property
    def inverse(self) -> np.ndarray:
        """A⁻¹ (n, n), read-only, formed once from the factor."""
        inverse = self.whitening.T @ self.whitening
        inverse.setflags(write=False)
        return inverse
