"""Joint-limit avoidance (spec §4–§5, the paper's (21)–(28)), and joint velocity limits.

Each joint has a buffer of width β inside its range. A joint in its buffer is a 1-D task
``x = q_i``, ``J = e_iᵀ``, activation ``h(q_i)`` (1 at the limit, 0 at the buffer's inner edge,
C¹), commanded to the inner edge it entered through: ``f* = kp (q_edge − q_i) − kv q̇_i``. A joint
outside its buffer has h = 0 and is exactly absent from the hierarchy. Put the group in a level above
everything else. Error (logs): ``q_edge − q_i``, the edge being the inner edge of the nearer buffer.

:class:`JointVelocityLimits` does the same for speeds: a joint whose |q̇_i| is in the buffer
``[fraction · v_i, v_i]`` below its velocity limit v_i is a 1-D task ``J = e_iᵀ`` of activation
``cosine_step((|q̇_i| − fraction · v_i) / ((1 − fraction) v_i))``, commanded back to the buffer's
inner edge, ``f* = kd (sign(q̇_i) fraction · v_i − q̇_i)``. It keeps a task that drives the arm
into a singular configuration from spinning its joints past their limits.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from taskstack.dynamics import DynamicsState, ModelInfo, read_only
from taskstack.errors import ValueRangeError
from taskstack.tasks.base import TaskBase, TaskGroup, TaskPart
from taskstack.tasks.tracking import DEFAULT_KP, DEFAULT_KV
from taskstack.validation import PerJoint, as_joint_names, as_positive, per_joint

#: The paper's buffer width, rad.
DEFAULT_BUFFER = 0.15

#: Limits, buffers, influences: per joint (taskstack.validation.PerJoint).
Limits = PerJoint


class JointLimits(TaskGroup):
    """One 1-D block per joint, active in a buffer inside each joint's limits.

    Args:
        lower: lower limits, rad: None (the robot description's), a scalar for every joint, a
            sequence in joint order, or a mapping joint name → value (others from the robot).
            The paper's experiments use ±0.78 rad.
        upper: upper limits, rad, as ``lower``.
        buffer: β, rad, scalar or per joint (sequence or mapping); default 0.15 (the paper's).
        joints: joints to guard (default every joint with finite limits).
        kp: position gain of the drive to the buffer edge, 1/s².
        kv: its velocity gain, 1/s.
    """

    def __init__(
        self,
        *,
        lower: Limits = None,
        upper: Limits = None,
        buffer: Limits = DEFAULT_BUFFER,
        joints: Sequence[str] | None = None,
        kp: float = DEFAULT_KP,
        kv: float = DEFAULT_KV,
        name: str | None = None,
    ) -> None:
        joints = as_joint_names(joints)
        super().__init__(name=name)
        self._lower_spec, self._upper_spec, self._buffer_spec = lower, upper, buffer
        self.joints = joints
        self.kp = as_positive("kp", kp, allow_zero=True)
        self.kv = as_positive("kv", kv, allow_zero=True)

    @classmethod
    def example(cls, model: ModelInfo) -> TaskBase:
        return cls()

    kind = "position_limit"

    def default_name(self) -> str:
        return "joint_limits"

    def on_bind(self, model: ModelInfo) -> None:
        n = model.nv
        lower = per_joint("lower", self._lower_spec, model, model.position_lower)
        upper = per_joint("upper", self._upper_spec, model, model.position_upper)
        buffer = per_joint("buffer", self._buffer_spec, model, np.full(n, DEFAULT_BUFFER))
        if self.joints is None:
            finite = np.isfinite(lower) & np.isfinite(upper)
            names = [j for i, j in enumerate(model.joint_names) if finite[i]]
        else:
            names = list(self.joints)
        self._indices = np.array([model.joint_id(j) for j in names], dtype=int)
        self._names = tuple(names)
        self.lower, self.upper, self.buffer = lower, upper, buffer
        for i in self._indices:
            joint = model.joint_names[i]
            if not (np.isfinite(lower[i]) and np.isfinite(upper[i])):
                raise ValueRangeError(
                    f"joint {joint!r} has no finite limits; give lower= and upper="
                )
            if not lower[i] < upper[i]:
                raise ValueRangeError(
                    f"joint {joint!r}: lower limit {lower[i]:g} rad must be below the upper "
                    f"limit {upper[i]:g} rad"
                )
            if not 0.0 < buffer[i] <= (upper[i] - lower[i]) / 2:
                raise ValueRangeError(
                    f"joint {joint!r}: buffer must be in (0, (upper − lower)/2] = "
                    f"(0, {(upper[i] - lower[i]) / 2:.4g}] rad, got {buffer[i]}"
                )
        idx = self._indices
        self._lo, self._up, self._beta = lower[idx], upper[idx], buffer[idx]
        self._middle = 0.5 * (self._lo + self._up)
        self._rows = [read_only(np.eye(n)[i : i + 1]) for i in idx]
        self._zero = read_only(np.zeros(1))

    def parts(self, state: DynamicsState, t: float) -> list[TaskPart]:
        q, dq = state.q[self._indices], state.dq[self._indices]
        lower, upper, beta = self._lo, self._up, self._beta
        edge = np.where(q < self._middle, lower + beta, upper - beta)  # the edge it entered through
        # Spec §4 for every joint at once (joint_limit_activation, vectorised).
        distance = np.minimum(q - lower, upper - q)
        h = np.where(
            distance <= 0.0,
            1.0,
            np.where(distance < beta, 0.5 * (1.0 + np.cos(np.pi * distance / beta)), 0.0),
        )
        command = self.kp * (edge - q) - self.kv * dq
        return _joint_parts(self._names, self._rows, self._zero, command, h, q, edge, "rad")


#: Where the velocity-limit buffer starts, as a fraction of each joint's velocity limit.
DEFAULT_VELOCITY_FRACTION = 0.8


class JointVelocityLimits(TaskGroup):
    """One 1-D block per joint, active when |q̇_i| is within ``(1 − fraction)`` of its limit.
    Put it in the top level (with :class:`JointLimits`).

    Args:
        limits: velocity limits, rad/s: None (the robot description's), a scalar, a sequence in
            joint order, or a mapping joint name → value (others from the robot).
        fraction: the buffer's inner edge as a fraction of the limit, in (0, 1).
        joints: joints to guard (default every joint with a finite velocity limit).
        kd: gain of the drive back to the buffer's edge, 1/s.
    """

    velocity_level = True
    kind = "velocity_limit"

    def __init__(
        self,
        *,
        limits: Limits = None,
        fraction: float = DEFAULT_VELOCITY_FRACTION,
        joints: Sequence[str] | None = None,
        kd: float = DEFAULT_KV,
        name: str | None = None,
    ) -> None:
        super().__init__(name=name)
        self.joints = as_joint_names(joints)
        self._limits_spec = limits
        self.fraction = as_positive("fraction", fraction)
        if not self.fraction < 1.0:
            raise ValueRangeError(f"fraction must be in (0, 1), got {fraction}")
        self.kd = as_positive("kd", kd)

    @classmethod
    def example(cls, model: ModelInfo) -> TaskBase:
        return cls()

    def default_name(self) -> str:
        return "velocity_limits"

    def on_bind(self, model: ModelInfo) -> None:
        n = model.nv
        limits = per_joint("velocity limits", self._limits_spec, model, model.velocity_limit)
        if self.joints is None:
            names = [j for i, j in enumerate(model.joint_names) if np.isfinite(limits[i])]
        else:
            names = list(self.joints)
        self._indices = np.array([model.joint_id(j) for j in names], dtype=int)
        for i in self._indices:
            if not (np.isfinite(limits[i]) and limits[i] > 0.0):
                raise ValueRangeError(
                    f"joint {model.joint_names[i]!r}: velocity limit must be finite and > 0 "
                    f"rad/s, got {limits[i]}; give limits="
                )
        self._names = tuple(names)
        self.limits = limits
        self._v = limits[self._indices]
        self._rows = [read_only(np.eye(n)[i : i + 1]) for i in self._indices]
        self._zero = read_only(np.zeros(1))

    def parts(self, state: DynamicsState, t: float) -> list[TaskPart]:
        dq = state.dq[self._indices]
        inner = self.fraction * self._v
        s = np.clip((np.abs(dq) - inner) / (self._v - inner), 0.0, 1.0)
        h = 0.5 - 0.5 * np.cos(np.pi * s)  # cosine_step, vectorised
        edge = np.where(dq < 0.0, -inner, inner)
        command = self.kd * (edge - dq)
        return _joint_parts(self._names, self._rows, self._zero, command, h, dq, edge, "rad/s")


def _joint_parts(
    names: Sequence[str],
    rows: Sequence[np.ndarray],
    zero: np.ndarray,
    command: np.ndarray,
    h: np.ndarray,
    x: np.ndarray,
    target: np.ndarray,
    unit: str,
) -> list[TaskPart]:
    """One 1-D part per guarded joint j: row e_jᵀ, no drift, command[j], h[j], error
    ``target − x``, coordinates x[j] (``unit``) and their target."""
    error = target - x
    return [
        TaskPart(
            name,
            row,
            zero,
            command[j : j + 1],
            float(h[j]),
            error[j : j + 1],
            x[j : j + 1],
            target[j : j + 1],
            (unit,),
        )
        for j, (name, row) in enumerate(zip(names, rows, strict=True))
    ]
