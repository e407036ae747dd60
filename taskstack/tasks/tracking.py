"""PD tracking of a reference, shared by the built-in tasks: gains, targets and feed-forward.

``f* = kp ⊙ e + kv ⊙ (ẋ_d − ẋ) + ẍ_d`` with e the task error (target − actual); without
feed-forward, or for a constant target, ẋ_d = ẍ_d = 0 and this is the paper's law (43)
``f* = kp (x_d − x) − kv ẋ``. Defaults kp = 400, kv = 40 (ω = 20 rad/s, critically damped).

A target is explicit: given at construction or by ``set_target``, or *held*, the current value
captured by ``hold`` (what ``set_target_from_configuration`` and a Controller's insertion do).
Sampling a tracking without a target raises :class:`~taskstack.errors.TargetError`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from taskstack.errors import TargetError, TaskstackError
from taskstack.references import Constant, Reference, ReferenceSample, Target, as_reference
from taskstack.validation import as_array, as_gain

DEFAULT_KP = 400.0
DEFAULT_KV = 40.0


class Tracking:
    """Target, gains and feed-forward of one tracked quantity; sampled at most once per tick.

    Args:
        target: a value, a Reference, a callable ``t -> value | ReferenceSample``, or None (none
            yet: :meth:`hold` or :meth:`set_target` gives one).
        kp, kv: gains, scalar or (dim,), 1/s² and 1/s.
        feedforward: use the reference's velocity and acceleration.
        dim: tangent dimension (velocities, errors).
        value_shape: shape of a target value ((3,) for a position, (3, 3) for a rotation).
        label: names the task in error messages.
        check: extra validation of target values (e.g. "is a rotation"), raising a TaskstackError.
    """

    def __init__(
        self,
        target: Target,
        kp: ArrayLike,
        kv: ArrayLike,
        feedforward: bool,
        dim: int,
        value_shape: tuple[int, ...],
        *,
        label: str,
        check: Callable[[np.ndarray], None] | None = None,
    ) -> None:
        self.kp = as_gain(f"{label} kp", kp, dim)
        self.kv = as_gain(f"{label} kv", kv, dim)
        self.feedforward = bool(feedforward)
        self._dim = dim
        self._value_shape = value_shape
        self._zero = np.zeros(dim)
        self._zero.setflags(write=False)
        self._label = label
        self._check = check
        self.set_target(target)

    @property
    def has_target(self) -> bool:
        """Whether a target is set (given, or held)."""
        return self._reference is not None

    def set_target(self, target: Target) -> None:
        """A new target (see the class docstring; None: none); a constant is validated at once."""
        reference = as_reference(target)
        constant = None  # a constant target, sampled once (checked before anything changes)
        if isinstance(reference, Constant):
            value = np.array(self._value(reference.value))  # a copy: the caller's stays writable
            value.setflags(write=False)
            reference = Constant(value)
            constant = ReferenceSample(value, self._zero, self._zero)
        self._constant: ReferenceSample | None = constant
        self._reference: Reference | None = reference
        self._cache: tuple[float, ReferenceSample] | None = None

    def hold(self, value: ArrayLike) -> None:
        """Hold ``value`` (a copy) as a constant target."""
        self.set_target(np.array(value, dtype=float))

    def sample(self, t: float) -> ReferenceSample:
        """The reference at ``t``, s; TargetError when no target is set."""
        if self._constant is not None:
            return self._constant
        if self._reference is None:
            raise TargetError.missing(self._label)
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
