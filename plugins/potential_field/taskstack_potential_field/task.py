"""The potential-field joint-limit baseline of the paper (spec §8, eqs. (44)–(45)).

For each guarded joint, with ρ = q − q̲ and ρ̄ = q − q̄ (negative inside the range) and the influence
distance ρ₀ (ρ̄₀ = −ρ₀)::

    f = η (1/ρ − 1/ρ₀) / ρ²        for ρ < ρ₀        (> 0: pushes away from the lower limit)
    f = η (1/ρ̄ − 1/ρ̄₀) / ρ̄²        for ρ̄₀ < ρ̄        (< 0: pushes away from the upper limit)
    f = 0                           otherwise

f is a unit-mass joint acceleration, rad/s², so η is in rad⁴/s²; the paper uses η = 0.5 and
ρ₀ = 0.08 rad. f is continuous at ρ₀ (it is 0 there) with a slope jump of η/ρ₀⁴ (rad/s² per rad).

**The singular region.** The law is singular at the limit (1/ρ²) and, beyond it (ρ < 0), its sign
flips: it would pull the joint further out. Here the distance is clamped, ``ρ ← max(ρ, ρ_min)`` (and
``ρ̄ ← min(ρ̄, −ρ_min)``) with ``ρ_min = clamp_ratio · ρ₀`` (default 0.1 ρ₀ = 0.008 rad): for ρ ≤ ρ_min
the field stays at its value at ρ_min, ``η (1/ρ_min − 1/ρ₀)/ρ_min²`` (878 906 rad/s² with the paper's
numbers), still pushing the joint back in. f is finite and continuous everywhere; the clamp changes
nothing while ρ > ρ_min.

The task is *additive* (:attr:`TaskBase.additive`): the controller adds ``h J_jlᵀ Λ_jl f`` to the
hierarchy's torque without priority or null-space projection, with ``J_jl`` the rows ``e_iᵀ`` of the
joints within ρ₀ of a limit and ``Λ_jl = pinv(J_jl A⁻¹ J_jlᵀ)``. Each tick it is one block: named by
the joints in range joined by ``+`` (``"potential_field_limits:elbow_pitch+wrist_pitch"``), with one
row per joint, activation 1; or ``"potential_field_limits:none"``, a zero row at activation 0, when no
joint is in range. A block name therefore always has the same row count, as run logs require. As in
the paper, Λ_jl couples the joints in range, so the torque jumps when a joint enters or leaves the
set while another is in it (its own f is 0 at ρ₀, but Λ_jl changes).

Logs (rad): x = q of the joints in range, x_desired = the edge of the influence region
(q̲ + ρ₀ or q̄ − ρ₀, where f vanishes), error = x_desired − x.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from taskstack.dynamics import DynamicsState, ModelInfo, read_only
from taskstack.errors import ShapeError, ValueRangeError
from taskstack.tasks import TaskBase, TaskGroup, TaskPart
from taskstack.validation import (
    PerJoint,
    as_array,
    as_in_interval,
    as_joint_names,
    as_positive,
    per_joint,
)

#: The paper's gain η, rad⁴/s².
DEFAULT_ETA = 0.5
#: The paper's influence distance ρ₀, rad.
DEFAULT_INFLUENCE = 0.08
#: ρ_min / ρ₀: the distance to a limit is clamped to at least ρ_min (see the module docstring).
DEFAULT_CLAMP_RATIO = 0.1


def repulsive_acceleration(
    q: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    influence: ArrayLike = DEFAULT_INFLUENCE,
    *,
    eta: float = DEFAULT_ETA,
    clamp_ratio: float = DEFAULT_CLAMP_RATIO,
) -> np.ndarray:
    """The field f, rad/s², at joint positions ``q`` (rad), elementwise (arrays broadcast).

    Args:
        q, lower, upper: joint positions and limits, rad (lower < upper).
        influence: ρ₀, rad, in (0, (upper − lower)/2].
        eta: η > 0, rad⁴/s².
        clamp_ratio: ρ_min / ρ₀ in (0, 1).
    """
    labels, values = ("q", "lower", "upper", "influence"), (q, lower, upper, influence)
    arrays = [as_array(label, value) for label, value in zip(labels, values, strict=True)]
    try:
        q, lower, upper, rho0 = np.broadcast_arrays(*arrays)
    except ValueError:
        shapes = [a.shape for a in arrays]
        raise ShapeError(
            f"q, lower, upper and influence must broadcast together, got {shapes}"
        ) from None
    eta, clamp_ratio = _eta(eta), _clamp_ratio(clamp_ratio)
    if np.any(lower >= upper):
        raise ValueRangeError(
            f"lower limits must lie below the upper ones, got {lower} and {upper}"
        )
    if np.any((rho0 <= 0.0) | (rho0 > (upper - lower) / 2)):
        raise ValueRangeError(
            f"influence ρ₀ must be in (0, (upper − lower)/2] = (0, {(upper - lower) / 2}] rad, "
            f"got {rho0}"
        )
    return _field(q, lower, upper, rho0, eta, clamp_ratio * rho0)[0]


class PotentialFieldLimits(TaskGroup):
    """The paper's potential-field joint-limit avoidance, added to the hierarchy without priority.

    Args:
        lower, upper: limits, rad: None (the robot description's), a scalar for every joint, a
            sequence in joint order, or a mapping joint name → value (others from the robot).
            The paper's experiments use ±0.78 rad.
        influence: ρ₀, rad, scalar or per joint (sequence or mapping); default 0.08 (the paper's).
        eta: η > 0, rad⁴/s²; default 0.5 (the paper's).
        clamp_ratio: ρ_min / ρ₀ in (0, 1): the distance to a limit is clamped to at least ρ_min,
            so the field is finite at and beyond the limit (module docstring).
        joints: joints to guard (default every joint with finite limits).
    """

    kind = "position_limit"  # summarised as joint-limit blocks (taskstack.metrics)
    #: Not a fade: a block per set of joints in range, at h = 1 (the paper's baseline; see the
    #: module docstring), so the kit does not check its activation for continuity.
    continuous_activation = False

    additive = True

    def __init__(
        self,
        *,
        lower: PerJoint = None,
        upper: PerJoint = None,
        influence: PerJoint = DEFAULT_INFLUENCE,
        eta: float = DEFAULT_ETA,
        clamp_ratio: float = DEFAULT_CLAMP_RATIO,
        joints: Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        self.joints = as_joint_names(joints)
        super().__init__(name=name)
        self._lower_spec, self._upper_spec, self._influence_spec = lower, upper, influence
        self.eta = _eta(eta)
        self.clamp_ratio = _clamp_ratio(clamp_ratio)

    @classmethod
    def example(cls, model: ModelInfo) -> TaskBase:
        """The robot's own limits with ρ₀ = 0.45 of each joint's half range, so that the random
        states of the conformance suite put some joints in range (the paper's 0.08 rad rarely)."""
        finite = np.isfinite(model.position_lower) & np.isfinite(model.position_upper)
        half = (model.position_upper - model.position_lower) / 2
        joints = [j for j, ok in zip(model.joint_names, finite, strict=True) if ok]
        return cls(influence=np.where(finite, 0.45 * half, 1.0).tolist(), joints=joints)

    def default_name(self) -> str:
        return "potential_field_limits"

    def on_bind(self, model: ModelInfo) -> None:
        n = model.nv
        lower = per_joint("lower", self._lower_spec, model, model.position_lower)
        upper = per_joint("upper", self._upper_spec, model, model.position_upper)
        influence = per_joint(
            "influence", self._influence_spec, model, np.full(n, DEFAULT_INFLUENCE)
        )
        if self.joints is None:
            names = [j for i, j in enumerate(model.joint_names) if np.isfinite(lower[i] + upper[i])]
        else:
            names = list(self.joints)
        indices = np.array([model.joint_id(j) for j in names], dtype=int)
        for i in indices:
            joint = model.joint_names[i]
            if not np.isfinite(lower[i] + upper[i]):
                raise ValueRangeError(
                    f"joint {joint!r} has no finite limits; give lower= and upper= for it"
                )
            if not lower[i] < upper[i]:
                raise ValueRangeError(
                    f"joint {joint!r}: lower limit {lower[i]} must lie below upper {upper[i]} rad"
                )
            half = (upper[i] - lower[i]) / 2
            if not 0.0 < influence[i] <= half:
                raise ValueRangeError(
                    f"joint {joint!r}: influence ρ₀ must be in (0, (upper − lower)/2] = "
                    f"(0, {half:.4g}] rad, got {influence[i]}"
                )
        self.lower, self.upper, self.influence = lower, upper, influence
        self._indices, self._names = indices, tuple(names)
        self._guarded = (lower[indices], upper[indices], influence[indices])
        self._rows = read_only(np.eye(n))
        self._idle = TaskPart(
            name="none",
            jacobian=read_only(np.zeros((1, n))),
            drift=read_only(np.zeros(1)),
            command=read_only(np.zeros(1)),
            activation=0.0,
            error=read_only(np.zeros(1)),
        )

    def parts(self, state: DynamicsState, t: float) -> list[TaskPart]:
        """One block: the joints within ρ₀ of a limit (activation 1), or ``none`` (activation 0)."""
        q = np.asarray(state.q)[self._indices]
        lower, upper, rho0 = self._guarded
        f, in_range, edge = _field(q, lower, upper, rho0, self.eta, self.clamp_ratio * rho0)
        near = np.flatnonzero(in_range)
        if near.size == 0:
            return [self._idle]
        m = near.size
        return [
            TaskPart(
                name="+".join(self._names[k] for k in near),
                jacobian=self._rows[self._indices[near]],
                drift=np.zeros(m),
                command=f[near],
                activation=1.0,
                error=edge[near] - q[near],
                x=q[near],
                x_desired=edge[near],
                x_units=("rad",) * m,
            )
        ]


def _field(
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    rho0: np.ndarray,
    eta: float,
    rho_min: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(f rad/s², in range, edge of the influence region rad), elementwise; the nearer limit acts."""
    upper_side = q >= 0.5 * (lower + upper)
    distance = np.where(upper_side, upper - q, q - lower)  # ρ or −ρ̄: > 0 inside the range
    in_range = distance < rho0
    r = np.maximum(distance, rho_min)  # the clamp: never 1/ρ² at or beyond the limit
    magnitude = np.where(in_range, eta * (1.0 / r - 1.0 / rho0) / r**2, 0.0)
    f = np.where(upper_side, -magnitude, magnitude)
    edge = np.where(upper_side, upper - rho0, lower + rho0)
    return f, in_range, edge


def _eta(eta: float) -> float:
    return as_positive("eta (η, rad⁴/s²)", eta)


def _clamp_ratio(clamp_ratio: float) -> float:
    return as_in_interval("clamp_ratio (ρ_min / ρ₀)", clamp_ratio, 0.0, 1.0)
