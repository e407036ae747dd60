"""Validation of user input, for the built-in tasks and for plugins: arrays of the right shape,
finite numbers in range, gains, joint lists and per-joint values.

Each helper returns the value normalised (a float, a float array) or raises a specific
:class:`~taskstack.errors.TaskstackError` whose message names the argument (``name``), what was
expected and what was given::

    from taskstack.validation import as_gain, as_in_interval, as_joint_names, as_positive

    self.kp = as_gain("kp", kp, 3)                        # scalar or (3,), >= 0
    self.eta = as_positive("eta", eta)                    # finite, > 0
    self.ratio = as_in_interval("clamp_ratio", ratio, 0.0, 1.0)   # in (0, 1)
    self.joints = as_joint_names(joints)                  # None or distinct names
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence, Set
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from taskstack.errors import (
    ActivationError,
    NonFiniteError,
    ShapeError,
    TaskError,
    ValueRangeError,
)

if TYPE_CHECKING:
    from taskstack.dynamics import ModelInfo

#: A per-joint value: None (a default), one value for every joint, a sequence in joint order, or
#: a mapping joint name → value (the other joints keep the default).
PerJoint = float | Sequence[float] | Mapping[str, float] | np.ndarray | None


def as_array(name: str, value: object, shape: Sequence[int | None] | None = None) -> np.ndarray:
    """Return ``value`` as a finite float array of ``shape`` (``None`` on an axis: any size on
    it; ``shape=None``: any shape).

    Raises ShapeError (stating the expected and the received shape) or NonFiniteError. A float
    array of the right shape is returned as is (the control loop's case: no conversion).
    """
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and shape is not None
        and value.shape == tuple(shape)  # never equal when shape holds None
        and math.isfinite(float(value.sum()))
    ):
        return value
    expected = "any shape" if shape is None else f"shape {_fmt(shape)}"
    try:
        array = np.asarray(cast(ArrayLike, value), dtype=float)  # what it is: checked here
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array of {expected}: {exc}") from None
    if shape is not None and (
        array.ndim != len(shape)
        or any(
            want is not None and got != want for got, want in zip(array.shape, shape, strict=True)
        )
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
    x = _number(name, value)
    if not math.isfinite(x):
        raise NonFiniteError(f"{name} must be finite, got {x}")
    if x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueRangeError(f"{name} must be {bound}, got {x}")
    return x


def as_gain(name: str, value: ArrayLike, dim: int) -> np.ndarray:
    """A gain given as a scalar or a (dim,) vector, as a non-negative finite (dim,) float array."""
    shape = (dim,) if np.ndim(value) else ()
    array = np.broadcast_to(as_array(name, value, shape), (dim,)).astype(float)
    if np.any(array < 0):
        raise ValueRangeError(f"{name} must be >= 0, got {array}")
    return array


def as_in_interval(
    name: str,
    value: object,
    low: float,
    high: float,
    *,
    closed: tuple[bool, bool] = (False, False),
) -> float:
    """``value`` as a float in the interval from ``low`` to ``high``, open at both ends unless
    ``closed`` says (low end, high end); else ShapeError / NonFiniteError / ValueRangeError."""
    x = _number(name, value)
    if not math.isfinite(x):
        raise NonFiniteError(f"{name} must be finite, got {x}")
    above = x >= low if closed[0] else x > low
    below = x <= high if closed[1] else x < high
    if not (above and below):
        interval = f"{'[' if closed[0] else '('}{low:g}, {high:g}{']' if closed[1] else ')'}"
        raise ValueRangeError(f"{name} must lie in {interval}, got {x}")
    return x


def as_joint_names(joints: Iterable[str] | None, name: str = "joints") -> tuple[str, ...] | None:
    """``joints`` checked: None (every joint), or a non-empty ordered collection (list, tuple,
    array, generator) of distinct joint names, as a tuple (resolved against a model later, by
    ``ModelInfo.joint_id``, which lists the joints)."""
    if joints is None:
        return None
    if isinstance(joints, str):
        raise TaskError(
            f"{name} must be a sequence of joint names, got the string {joints!r} "
            f"(write [{joints!r}])"
        )
    if isinstance(joints, Set | Mapping) or not isinstance(joints, Iterable):
        raise TaskError(
            f"{name} must be an ordered sequence of joint names (a list or a tuple), got "
            f"{type(joints).__name__} {joints!r}"
        )
    names = tuple(str(j) if isinstance(j, str) else j for j in joints)  # numpy str_ → str
    if (
        not names
        or not all(isinstance(j, str) and j for j in names)
        or len(set(names)) != len(names)
    ):
        raise TaskError(
            f"{name} must be a non-empty sequence of distinct joint names (or None: every joint), "
            f"got {list(names)!r}"
        )
    return names


def per_joint(name: str, spec: PerJoint, model: ModelInfo, default: ArrayLike) -> np.ndarray:
    """A per-joint array (n,) from None (``default``), a scalar, a sequence in joint order, or a
    mapping joint name → value (the other joints keep ``default``); finite values only."""
    n = model.nv
    values = np.array(default, dtype=float)
    if spec is None:
        return values
    if isinstance(spec, Mapping):
        for joint, value in spec.items():
            values[model.joint_id(joint)] = float(as_array(f"{name}[{joint!r}]", value, ()))
        return values
    if np.ndim(spec) == 0:
        return np.full(n, float(as_array(name, spec, ())))
    try:
        return as_array(name, spec, (n,)).copy()
    except ShapeError:
        raise ShapeError(
            f"{name} must be a scalar, a mapping joint name → value, or a sequence of {n} values "
            f"in the order {model.joint_names}; got {np.shape(spec)}"
        ) from None


def _number(name: str, value: object) -> float:
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ShapeError(f"{name} must be a number, got {value!r}") from None


def _fmt(shape: Sequence[int | None]) -> str:
    inner = ", ".join("any" if s is None else str(s) for s in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"
