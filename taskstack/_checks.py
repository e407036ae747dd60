"""Input normalisation shared by the public entry points: arrays of the right shape, finite, in range."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from taskstack.errors import ActivationError, NonFiniteError, ShapeError, ValueRangeError


def as_array(name: str, value: object, shape: Sequence[int | None]) -> np.ndarray:
    """Return ``value`` as a finite float array of ``shape`` (``None`` = any size on that axis).

    Raises ShapeError (stating the expected and the received shape) or NonFiniteError. A float
    array of the right shape is returned as is (the control loop's case: no conversion).
    """
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == tuple(shape)  # never equal when shape holds None
        and math.isfinite(float(value.sum()))
    ):
        return value
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array of shape {_fmt(shape)}: {exc}") from None
    if array.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(array.shape, shape, strict=True)
    ):
        raise ShapeError(f"{name} must have shape {_fmt(shape)}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise NonFiniteError(f"{name} holds non-finite values (NaN or inf): {array}")
    return array


def as_activation(name: str, value: object) -> float:
    """Return ``value`` as a float in [0, 1], or raise ActivationError."""
    try:
        h = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ActivationError(f"{name} must be a number in [0, 1], got {value!r}") from None
    if not (math.isfinite(h) and 0.0 <= h <= 1.0):
        raise ActivationError(f"{name} must lie in [0, 1], got {h}")
    return h


def as_positive(name: str, value: object, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float > 0 (or >= 0), or raise NonFiniteError / ValueRangeError."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ShapeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise NonFiniteError(f"{name} must be finite, got {x}")
    if x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueRangeError(f"{name} must be {bound}, got {x}")
    return x


def _fmt(shape: Sequence[int | None]) -> str:
    inner = ", ".join("any" if s is None else str(s) for s in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"
