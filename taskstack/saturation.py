"""Joint torque limits: which joints a torque exceeds, and limiting it with priorities respected.

    limits = TorqueLimits.from_model(model)                   # the URDF's effort limits
    limits = TorqueLimits.from_model(model, {"panda_joint7": 5.0})   # some overridden, N·m
    result = limits.enforce(level_tau)                        # level_tau: (levels, n), top first
    result.tau, result.scale, result.over

The torque of a stack is a sum of per-level parts c_k, each in the dynamically consistent null
space of the levels above it (:attr:`taskstack.engine.EngineResult.level_tau`): scaling a level's
part leaves the accelerations of the levels above untouched. :meth:`TorqueLimits.enforce` keeps a
share s_k ∈ [0, 1] of each part, ``τ = Σ_k s_k c_k``, with |τ_j| ≤ limit_j, chosen as the unique
minimiser of ``Σ_k w_k (1 − s_k)²`` with priority weights ``w_k = ρ^(K−1−k) |c_k|²`` (ρ = 1000 per
level, the top level heaviest): when the sum fits, every s_k = 1; otherwise lower priorities give
way first — a level gives up about ρ times less torque than the level below it, so the levels
above keep their task accelerations to within that ratio — and, the minimiser of a strictly convex function
over a feasible set that moves continuously (s = 0 is always feasible), the result is continuous
in the parts. (A strictly lexicographic choice — each level whole until the one below has given
everything — cannot be continuous: where a lower part cancels part of an upper one, the sum can
fit while the upper part alone does not.) If even the top level's part does not fit, it is scaled
down too, its task accelerations (and the share of gravity compensation it carries) shrinking in
proportion.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from taskstack._checks import as_array
from taskstack.dynamics import ModelInfo
from taskstack.errors import UnknownJointError, ValueRangeError

__all__ = ["LimitedTorque", "TorqueLimits"]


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
        count = len(parts)
        ratio = min(PRIORITY_RATIO, 1e12 ** (1.0 / max(count - 1, 1)))
        # ρ per level, times |c_k|²: the torque a level gives up is ρ times less than the level
        # below gives, whatever their sizes (a zero part keeps weight 1: its share does nothing).
        size2 = np.einsum("kn,kn->k", parts, parts)
        weights = ratio ** np.arange(count - 1, -1, -1, dtype=float) * np.where(
            size2 > 0.0, size2, 1.0
        )
        finite = np.isfinite(self.limit)
        C = parts.T[finite]  # (joints with a limit, k): τ = C s
        A = np.vstack([C, -C, np.eye(count), -np.eye(count)])
        b = np.concatenate(
            [self.limit[finite], self.limit[finite], np.ones(count), np.zeros(count)]
        )
        share = np.clip(_convex_qp(weights, A, b), 0.0, 1.0)  # round-off of the last step
        tau = share @ parts
        # The active-set steps keep the limits to round-off; shrink uniformly what is left over
        # (s = 0 fits, so a factor ≤ 1 does), so that τ = Σ s_k c_k holds exactly.
        ratio = np.abs(tau) / self.limit
        worst = float(ratio.max())
        if worst > 1.0:
            share = share / worst
            tau = share @ parts
        return LimitedTorque(tau, tuple(share.tolist()), over)


#: Weight ratio between consecutive levels in :meth:`TorqueLimits.enforce`.
PRIORITY_RATIO = 1e3


def _convex_qp(weights: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min Σ w_k (1 − s_k)² subject to A s ≤ b, from the feasible s = 0 (b ≥ 0): the primal
    active-set method (Nocedal and Wright, Algorithm 16.3), every iterate feasible. Returns the
    minimiser (k,), or the last feasible iterate if a degenerate problem exhausts the
    iterations."""
    k = len(weights)
    H = 2.0 * weights
    g = -2.0 * weights  # gradient of the objective at s: H s + g
    s = np.zeros(k)
    working: list[int] = []  # constraints held as equalities
    for _ in range(10 * (len(b) + k)):
        gradient = H * s + g
        rows = A[working]
        m = len(working)
        kkt = np.zeros((k + m, k + m))
        kkt[:k, :k] = np.diag(H)
        kkt[:k, k:] = rows.T
        kkt[k:, :k] = rows
        rhs = np.concatenate([-gradient, np.zeros(m)])
        try:  # exact where the working rows are independent (lstsq would truncate: H spans ρ^K)
            solution = np.linalg.solve(kkt, rhs)
        except np.linalg.LinAlgError:
            solution = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
        step, multipliers = solution[:k], solution[k:]
        if np.abs(step).max(initial=0.0) <= 1e-10:  # shares are in [0, 1]
            if m == 0 or multipliers.min() >= -1e-12 * np.abs(multipliers).max(initial=1.0):
                return s
            working.pop(int(np.argmin(multipliers)))  # leave the most binding wrong-signed one
            continue
        length, blocking = 1.0, -1
        moving = A @ step
        for i in np.flatnonzero(moving > 1e-15):
            if i in working:
                continue
            room = (b[i] - A[i] @ s) / moving[i]
            if room < length:
                length, blocking = max(room, 0.0), int(i)
        s = s + length * step
        if blocking >= 0:
            working.append(blocking)
    return s
