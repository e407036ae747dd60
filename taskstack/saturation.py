"""Joint torque limits: which joints a torque exceeds, and limiting it with priorities respected.

    limits = TorqueLimits.from_model(model)                   # the URDF's effort limits
    limits = TorqueLimits.from_model(model, {"panda_joint7": 5.0})   # some overridden, N·m
    result = limits.enforce(level_tau)                        # level_tau: (levels, n), top first
    result.tau, result.scale, result.over

The torque of a stack is a sum of per-level parts c_k, each in the dynamically consistent null
space of the levels above it (:attr:`taskstack.engine.EngineResult.level_tau`): scaling a level's
part leaves the accelerations of the levels above untouched. :meth:`TorqueLimits.enforce` keeps a
share s_k ∈ [0, 1] of each part, ``τ = Σ_k s_k c_k``, with |τ_j| ≤ limit_j, chosen as the unique
minimiser of ``Σ_k w_k (1 − s_k)²`` with priority weights ``w_k = ρ^(K−1−k) |c_k|²`` (ρ = 100 per
level, the top level heaviest): when the sum fits, every s_k = 1; otherwise lower priorities give
way first — a level gives up about ρ times less torque than the level below it, so the levels
above keep their task accelerations to within that ratio — and, the minimiser of a strictly convex function
over a feasible set that moves continuously (s = 0 is always feasible), the result is continuous
in the parts. (A strictly lexicographic choice — each level whole until the one below has given
everything — cannot be continuous: where a lower part cancels part of an upper one, the sum can
fit while the upper part alone does not.) If even the top level's part does not fit, it is scaled
down too, its task accelerations (and the share of gravity compensation it carries) shrinking in
proportion.

Measured limits of this choice: the minimiser is continuous but can be steep — on random paths of
the parts (K = 2..5, 7 joints) the limited torque moved up to ~500 times faster than the parts
where the binding joint changes and a level that contributes little to it takes up the room — and
a call costs 0.5 ms (median; p99 2.6 ms) when the limits bind. Finer shares (per joint and level)
or a rate limit on the shares are what would make it smooth and cheap.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from taskstack.dynamics import ModelInfo
from taskstack.errors import UnknownJointError, ValueRangeError
from taskstack.validation import as_array


@dataclass(frozen=True)
class LimitedTorque:
    """A torque brought within the limits.

    Attributes:
        tau: the limited torque (n,), N·m.
        scale: the factor applied to each part (parts,), 1.0 where it fit whole.
        over: indices of the joints the unlimited torque exceeded.
    """

    tau: np.ndarray
    scale: tuple[float, ...]
    over: tuple[int, ...]


@dataclass(frozen=True)
class TorqueLimits:
    """Symmetric joint torque limits |τ_j| ≤ limit_j (n,), N·m (inf: none)."""

    joint_names: tuple[str, ...]
    limit: np.ndarray

    @classmethod
    def from_model(
        cls, model: ModelInfo, overrides: Mapping[str, float] | Sequence[float] | None = None
    ) -> TorqueLimits:
        """The model's effort limits (the URDF's), with ``overrides``: a limit per joint name
        (the others kept) or one per joint (n,), N·m, each > 0 (inf: no limit)."""
        names = tuple(model.joint_names)
        limit = np.array(model.effort_limit, dtype=float)
        if isinstance(overrides, Mapping):
            for name, value in overrides.items():
                if name not in names:
                    raise UnknownJointError("joint", name, names, "in the torque limits")
                limit[names.index(name)] = float(value)
        elif overrides is not None:
            limit = as_array("torque limits", overrides, (len(names),)).copy()
        if np.any(np.isnan(limit)) or np.any(limit <= 0.0):
            shown = dict(zip(names, limit.tolist(), strict=True))
            raise ValueRangeError(f"torque limits must be > 0 N·m (inf for none), got {shown}")
        limit.setflags(write=False)
        return cls(names, limit)

    def over(self, tau: np.ndarray) -> tuple[int, ...]:
        """Indices of the joints whose |τ| exceeds its limit."""
        exceeded = np.abs(tau) > self.limit
        return tuple(np.flatnonzero(exceeded).tolist()) if exceeded.any() else ()

    def enforce(self, parts: np.ndarray) -> LimitedTorque:
        """The sum of ``parts`` (k, n), highest priority first, limited as the module docstring
        says."""
        parts = np.asarray(parts, dtype=float)
        total = parts.sum(axis=0)
        over = self.over(total)
        if not over:
            return LimitedTorque(total, (1.0,) * len(parts), ())
        size2 = np.einsum("kn,kn->k", parts, parts)
        present = np.flatnonzero(size2 > 0.0)  # a zero part keeps its share 1: it adds nothing
        count = len(present)
        # ρ per level (top heaviest), times |c_k|²: the torque a level gives up is about ρ times
        # less than the level below gives, whatever their sizes.
        rank = np.arange(count - 1, -1, -1, dtype=float)
        weights = PRIORITY_RATIO**rank * size2[present]
        finite = np.isfinite(self.limit)
        C = parts[present].T[finite]  # (joints with a limit, k): τ = C s
        A = np.vstack([C, -C, np.eye(count), -np.eye(count)])
        b = np.concatenate(
            [self.limit[finite], self.limit[finite], np.ones(count), np.zeros(count)]
        )
        share = np.ones(len(parts))
        share[present] = np.clip(_convex_qp(weights, A, b), 0.0, 1.0)  # round-off of the end
        tau = share @ parts
        # The active-set steps keep the limits to round-off; shrink uniformly what is left over
        # (s = 0 fits, so a factor ≤ 1 does), so that τ = Σ s_k c_k holds exactly.
        ratio = np.abs(tau) / self.limit
        worst = float(ratio.max())
        if worst > 1.0:
            share = share / worst
            tau = share @ parts
        return LimitedTorque(tau, tuple(share.tolist()), over)


#: Weight ratio between consecutive levels in :meth:`TorqueLimits.enforce` (larger: closer to
#: strict priorities, and steeper as a level starts to give way).
PRIORITY_RATIO = 100.0


def _convex_qp(weights: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min Σ w_k (1 − s_k)² subject to A s ≤ b, from the feasible s = 0 (b ≥ 0): the primal
    active-set method (Nocedal and Wright, Algorithm 16.3), every iterate feasible. Each step is
    taken in the coordinates z = √w s (well scaled whatever the weights): the unconstrained step
    projected on the null space of the working rows, by an SVD that also finds their rank.
    Returns the minimiser (k,), or the last feasible iterate if a degenerate problem exhausts
    the iterations."""
    k = len(weights)
    root = np.sqrt(weights / weights.max())  # the objective scaled to max weight 1: same minimiser
    scaled_rows = A / root  # constraints in z: (A D⁻¹) z ≤ b
    s = np.zeros(k)
    working: list[int] = []  # constraints held as equalities
    for _ in range(4 * (len(b) + k)):
        z_gradient = root * (s - 1.0)  # ∇ of ½‖D (s − 1)‖² in z
        if working:
            rows = scaled_rows[working]
            _, singular, Vt = np.linalg.svd(rows, full_matrices=False)
            basis = Vt[singular > 1e-12 * singular.max()]  # the working rows' span, in z
            step_z = -(z_gradient - basis.T @ (basis @ z_gradient))
        else:
            rows, step_z = scaled_rows[:0], -z_gradient
        if np.abs(step_z).max(initial=0.0) <= 1e-12 * max(1.0, np.abs(z_gradient).max()):
            if not working:
                return s
            multipliers = np.linalg.lstsq(rows.T, -z_gradient, rcond=None)[0]
            if multipliers.min() >= -1e-10 * max(1.0, np.abs(multipliers).max()):
                return s
            working.pop(int(np.argmin(multipliers)))  # leave the most wrongly signed one
            continue
        step = step_z / root
        length, blocking = 1.0, -1
        moving = A @ step
        for i in np.flatnonzero(moving > 0.0):
            if i in working:
                continue
            room = (b[i] - A[i] @ s) / moving[i]
            if room < length:
                length, blocking = max(room, 0.0), int(i)
        s = s + length * step
        if blocking >= 0:
            working.append(blocking)
    return s
