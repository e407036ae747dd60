"""Reference trajectories for task targets: a value with optional velocity and acceleration.

A task target may be given as a plain value (held constant), a :class:`Reference`, or a callable
``t -> value | ReferenceSample``. Velocities and accelerations are in the task's tangent space (for a
rotation target: angular velocity and acceleration in world axes, rad/s and rad/s²); ``None`` means
zero. Tasks with ``feedforward=True`` add them to their PD law (spec §1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from taskstack.errors import ShapeError
from taskstack.validation import as_array, as_positive


@dataclass(frozen=True)
class ReferenceSample:
    """A reference at one instant: value, and its first two derivatives (None = zero)."""

    value: np.ndarray
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None


@runtime_checkable
class Reference(Protocol):
    """Anything that samples a target at time t (s)."""

    def sample(self, t: float) -> ReferenceSample:
        """The reference at time ``t``, s."""
        ...


@dataclass(frozen=True)
class Constant:
    """A target held still."""

    value: np.ndarray

    def sample(self, t: float) -> ReferenceSample:
        """The constant value, zero velocity and acceleration."""
        return ReferenceSample(np.asarray(self.value, dtype=float))


class MinimumJerk:
    """Minimum-jerk motion from ``start`` to ``goal`` (same shape) over ``duration`` s from
    ``start_time`` s: ``x = start + (goal − start)·s(τ)``, ``s = 10τ³ − 15τ⁴ + 6τ⁵``. Held before and
    after. Zero velocity and acceleration at both ends."""

    def __init__(
        self, start: np.ndarray, goal: np.ndarray, duration: float, start_time: float = 0.0
    ) -> None:
        self.start = as_array("start", start, (None,))
        self.goal = as_array("goal", goal, self.start.shape)
        self.duration = as_positive("duration", duration)
        self.start_time = float(start_time)

    def sample(self, t: float) -> ReferenceSample:
        """Position, velocity and acceleration at ``t``."""
        tau = min(max((t - self.start_time) / self.duration, 0.0), 1.0)
        delta = self.goal - self.start
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / self.duration
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / self.duration**2
        return ReferenceSample(self.start + s * delta, ds * delta, dds * delta)


class RotationMinimumJerk:
    """Minimum-jerk rotation from ``start`` to ``goal`` (rotation matrices, frame → world) about the
    fixed world axis of ``log(goal startᵀ)``: ``R = exp(s(τ) θ) start``, angular velocity ``ṡ θ`` and
    acceleration ``s̈ θ`` in world axes (rad/s, rad/s²); s as in :class:`MinimumJerk`."""

    def __init__(
        self, start: np.ndarray, goal: np.ndarray, duration: float, start_time: float = 0.0
    ) -> None:
        self.start = as_array("start", start, (3, 3))
        self.goal = as_array("goal", goal, (3, 3))
        angle = pin.log3(self.goal @ self.start.T)
        self._angle = MinimumJerk(np.zeros(3), angle, duration, start_time)

    def sample(self, t: float) -> ReferenceSample:
        """Rotation, angular velocity and angular acceleration at ``t``."""
        angle = self._angle.sample(t)
        rotation = pin.exp3(angle.value) @ self.start
        return ReferenceSample(rotation, angle.velocity, angle.acceleration)


class Function:
    """Wraps ``fn(t) -> value | ReferenceSample`` as a Reference."""

    def __init__(self, fn: Callable[[float], np.ndarray | ReferenceSample]) -> None:
        self.fn = fn

    def sample(self, t: float) -> ReferenceSample:
        """``fn(t)``, wrapped in a ReferenceSample when it returned a bare value."""
        out = self.fn(t)
        return out if isinstance(out, ReferenceSample) else ReferenceSample(np.asarray(out, float))


#: What a task's target may be given as: a value (array-like, held constant), a Reference, a
#: callable ``t -> value | ReferenceSample``, or None (no target yet).
Target = ArrayLike | Reference | Callable[[float], "np.ndarray | ReferenceSample"] | None


def as_reference(target: Target) -> Reference | None:
    """None, a Reference, a callable or a constant value, as a Reference (None stays None)."""
    if target is None or isinstance(target, Reference):
        return target
    if callable(target):
        return Function(target)
    try:
        return Constant(np.array(target, dtype=float))
    except (TypeError, ValueError):
        raise ShapeError(
            f"a target must be an array, a Reference or a callable t -> value, got {target!r}"
        ) from None
