"""PD tracking of a reference, shared by the built-in tasks: gains, targets and feed-forward.

``f* = kp ⊙ e + kv ⊙ (ẋ_d − ẋ) + ẍ_d`` with e the task error (target − actual); without
feed-forward, or for a constant target, ẋ_d = ẍ_d = 0 and this is the paper's law (43)
``f* = kp (x_d − x) − kv ẋ``. Defaults kp = 400, kv = 40 (ω = 20 rad/s, critically damped).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from taskstack._checks import as_array
from taskstack.errors import TaskstackError, ValueRangeError
from taskstack.references import Constant, Reference, ReferenceSample, as_reference

DEFAULT_KP = 400.0
DEFAULT_KV = 40.0


def gain(name: str, value: object, dim: int) -> np.ndarray:
    """A gain given as a scalar or a (dim,) vector, as a non-negative (dim,) array."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(dim, float(array))
    array = as_array(name, array, (dim,))
    if np.any(array < 0):
        raise ValueRangeError(f"{name} must be >= 0, got {array}")
    return array


class Tracking:
    """Target, gains and feed-forward of one tracked quantity; sampled at most once per tick.

    Args:
        target: a value, a Reference, a callable ``t -> value | ReferenceSample``, or None (hold the
            value the task has when it is first evaluated).
        kp, kv: gains, scalar or (dim,).
        feedforward: use the reference's velocity and acceleration.
        dim: tangent dimension (velocities, errors).
        value_shape: shape of a target value ((3,) for a position, (3, 3) for a rotation).
        label: names the task in error messages.
        check: extra validation of target values (e.g. "is a rotation"), raising a TaskstackError.
    """

    def __init__(
        self,
        target: object,
        kp: object,
        kv: object,
        feedforward: bool,
        dim: int,
        value_shape: tuple[int, ...],
        *,
        label: str,
        check: Callable[[np.ndarray], None] | None = None,
    ) -> None:
        self.kp = gain(f"{label} kp", kp, dim)
        self.kv = gain(f"{label} kv", kv, dim)
        self.feedforward = bool(feedforward)
        self._dim = dim
        self._value_shape = value_shape
        self._zero = np.zeros(dim)
        self._zero.setflags(write=False)
        self._label = label
        self._check = check
        self.set_target(target)

    def set_target(self, target: object) -> None:
        """A new target (see the class docstring); a constant is validated at once."""
        reference = as_reference(target)
        if isinstance(reference, Constant):
            reference = Constant(self._value(reference.value))
        self._reference: Reference | None = reference
        self._cache: tuple[float, ReferenceSample] | None = None
        self._constant: ReferenceSample | None = None  # a held target: sampled once, for good

    def sample(self, t: float, current: np.ndarray) -> ReferenceSample:
        """The reference at ``t``; the first call with no target holds ``current``."""
        if self._constant is not None:
            return self._constant
        if self._reference is None:
            self._reference = Constant(self._value(np.array(current, dtype=float)))
        if isinstance(self._reference, Constant):  # validated when set: no per-tick checks
            zero, value = np.zeros(self._dim), np.array(self._reference.value)
            for array in (zero, value):
                array.setflags(write=False)
            self._constant = ReferenceSample(value, zero, zero)
            return self._constant
        if self._cache is None or self._cache[0] != t:
            raw = self._reference.sample(t)
            self._cache = (
                t,
                ReferenceSample(
                    self._value(raw.value),
                    self._tangent("target velocity", raw.velocity),
                    self._tangent("target acceleration", raw.acceleration),
                ),
            )
        return self._cache[1]

    def law(self, error: np.ndarray, velocity: np.ndarray, sample: ReferenceSample) -> np.ndarray:
        """``kp e + kv (ẋ_d − ẋ) + ẍ_d`` (dim,)."""
        return self.kp * error + self.kv * (sample.velocity - velocity) + sample.acceleration

    def _value(self, value: object) -> np.ndarray:
        array = as_array(f"{self._label} target", value, self._value_shape)
        if self._check is not None:
            try:
                self._check(array)
            except TaskstackError as exc:
                raise type(exc)(f"{self._label}: {exc}") from None
        return array

    def _tangent(self, what: str, value: object) -> np.ndarray:
        if value is None or not self.feedforward:
            return self._zero
        return as_array(f"{self._label} {what}", value, (self._dim,))
