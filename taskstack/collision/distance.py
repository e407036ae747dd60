"""The narrow phase: coal's signed distance of one pair, then its Jacobian J_d and drift.

coal returns the signed distance d (negative in penetration), the witness points p1 (robot body)
and p2 (obstacle or second body) and the unit normal n, with ``p2 = p1 + d n`` (n points from the
first body to the second when they are apart). A sphere or a capsule is a *core* (a point, a
segment) swept by its radius, a box or a convex hull its own core (r = 0); the core witnesses
``a1 = p1 − r1 n``, ``a2 = p2 + r2 n`` are the closest core points, and ``ρ = d + r1 + r2 =
nᵀ(a2 − a1)`` is the core distance. For a body point a attached to a frame with origin o, the
world-aligned point Jacobian is ``J(a) = J_lin − [a − o]× J_ang`` (the frame's rows shifted), its
velocity ``v(a) = J(a) q̇`` and its acceleration at q̈ = 0 (its drift)
``γ(a) = γ_lin + γ_ang × (a − o) + ω × (ω × (a − o))``, γ the frame's drift. A static obstacle's
points have J = 0, v = 0, γ = 0.

* ``ḋ = nᵀ (v(a2) − v(a1))``, so ``J_d = nᵀ (J(a2) − J(a1)) = nᵀ (J(p2) − J(p1))`` (the
  two agree since ``nᵀ [n]× = 0``), ``−nᵀ J(p1)`` for a static obstacle. The witnesses' sliding
  over the surfaces is tangent to them and does not change d at first order (envelope theorem).
* The drift is ``d̈`` at q̈ = 0. Locally ``ρ = min_u |r(t, u)|``, ``r = a2 − a1`` over the
  witnesses' free coordinates u (one along a capsule's axis when its core witness is inside the
  segment, none at an end cap or for a sphere; on a box or a hull, two on a face, one along an
  edge, none at a vertex), each moving the witness along a unit column g_j of G (3, k) with rate
  ``ġ_j = ω × g_j`` (0 on an obstacle). With ``ṙ = v(a2) − v(a1)`` and ``r̈ = γ(a2) − γ(a1)`` at
  fixed u, ``P = I − n nᵀ``, differentiating the minimum twice (implicit function theorem,
  ``∂ρ/∂u = 0`` at the witnesses)::

      d̈ = nᵀ r̈ + ṙᵀ P ṙ / ρ − ρ bᵀ (Gᵀ P G)⁺ b,     b_j = ġ_jᵀ n + g_jᵀ ṙ / ρ

  The first term is the core witnesses' accelerations as body points; the second, the normal's
  rotation; the third takes back what the witnesses' sliding gives (zero when k = 0, e.g. two
  spheres; for a sphere against a face it cancels the second: the distance to a plane is
  linear). The frame accelerations alone, ``nᵀ(γ(p2) − γ(p1))`` at the surface witnesses, are
  wrong by O(|ṙ|²/ρ) (measured > 1e-3 m/s² in ``tests/test_collision.py``). The formula holds in
  penetration too, a core inside a box included (ρ < 0), as long as the cores do not meet
  (ρ = 0: n is undefined there and the drift falls back to ``nᵀ r̈``).

d is smooth where the witnesses are unique and do not change feature; it is only C¹ where a
capsule's witness passes onto its end cap or a box's or hull's witness onto an edge, and J_d jumps
where the witnesses jump (parallel capsules, a flat face parallel to another face or an edge, a
core inside a box crossing the box's medial plane), where Gᵀ P G is singular and its
pseudo-inverse is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np

from taskstack.collision.shapes import (
    FEATURE_TOLERANCE,
    Capsule,
    ConvexHull,
    Shape,
    Sphere,
    Vector,
)
from taskstack.dynamics import FrameState, read_only

__all__ = ["PairDistance", "Placed", "pair_distance"]


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class PairDistance:
    """A pair within the broad-phase margin, at one state.

    Attributes:
        name: ``"<body>~<obstacle or body>"``.
        distance: signed distance d, m (negative in penetration).
        point_on_body_in_world: witness p1 on the robot body (3,), m.
        point_on_other_in_world: witness p2 on the obstacle or second body (3,), m.
        normal_in_world: unit normal n (3,), ``p2 = p1 + d n``.
        jacobian: J_d (1, n), m/rad: ``ḋ = J_d q̇``.
        rate: ḋ, m/s.
        drift: d̈ at q̈ = 0, m/s² (``J̇_d q̇``).
    """

    name: str
    distance: float
    point_on_body_in_world: np.ndarray
    point_on_other_in_world: np.ndarray
    normal_in_world: np.ndarray
    jacobian: np.ndarray
    rate: float
    drift: float


class Placed:
    """A body or an obstacle at one state, as the narrow phase needs it (world axes).

    Attributes: ``shape``, ``origin`` (3,) m and ``rotation`` (3, 3) of the shape's frame in the
    world, and the robot ``frame`` it moves with (None for an obstacle).
    """

    __slots__ = ("frame", "origin", "rotation", "shape")

    def __init__(
        self, shape: Shape, origin: np.ndarray, rotation: np.ndarray, frame: FrameState | None
    ) -> None:
        self.shape, self.origin, self.rotation, self.frame = shape, origin, rotation, frame


def pair_distance(
    name: str,
    first: Placed,
    second: Placed,
    distance: float,
    result: coal.DistanceResult,
    nv: int,
) -> PairDistance:
    """J_d (1, nv) and the drift of a pair coal measured: ``distance`` and ``result`` (its
    witnesses and normal) are coal's answer for ``first`` and ``second`` (module docstring).
    The 3-vector algebra runs on Python floats: numpy's per-call cost dominates at this size."""
    p1, p2 = result.getNearestPoint1(), result.getNearestPoint2()
    normal = _normal(result.normal.tolist(), p1, p2, first, second)
    r1, r2 = first.shape.core_radius, second.shape.core_radius
    rho = distance + r1 + r2  # core distance, = nᵀ(a2 − a1)

    jacobian = np.zeros(nv)
    velocity = (0.0, 0.0, 0.0)  # ṙ = v(a2) − v(a1)
    acceleration = (0.0, 0.0, 0.0)  # r̈ = γ(a2) − γ(a1)
    columns: list[Vector] = []  # g_j
    rates: list[Vector] = []  # ġ_j
    for placed, point, radius, sign in ((first, p1, -r1, -1.0), (second, p2, r2, 1.0)):
        core = _add(tuple(point.tolist()), _scale(radius, normal))  # a1 = p1 − r1 n, a2 = p2 + r2 n
        omega = None
        frame = placed.frame
        if frame is not None:
            offset = _sub(core, tuple(frame.position_in_world.tolist()))
            twist, gamma = frame.velocity_in_world.tolist(), frame.drift_in_world.tolist()
            omega = (twist[3], twist[4], twist[5])
            gamma_ang = (gamma[3], gamma[4], gamma[5])
            # nᵀ J(a) = nᵀ J_lin + (offset × n)ᵀ J_ang
            row = np.array((*normal, *_cross(offset, normal)))
            jacobian += sign * (row @ frame.jacobian_in_world)
            point_velocity = _add((twist[0], twist[1], twist[2]), _cross(omega, offset))
            point_drift = _add(
                _add((gamma[0], gamma[1], gamma[2]), _cross(gamma_ang, offset)),
                _cross(omega, _cross(omega, offset)),
            )
            velocity = _add(velocity, _scale(sign, point_velocity))
            acceleration = _add(acceleration, _scale(sign, point_drift))
        for axis in free_axes(placed, core):
            columns.append(axis)
            rates.append((0.0, 0.0, 0.0) if omega is None else _cross(omega, axis))

    rate = _dot(normal, velocity)
    drift = _dot(normal, acceleration)
    if abs(rho) > 1e-9:  # cores apart: the normal turns, the witnesses slide
        drift += (_dot(velocity, velocity) - rate * rate) / rho
        if columns:
            b = [
                _dot(g_rate, normal) + _dot(g, velocity) / rho
                for g, g_rate in zip(columns, rates, strict=True)
            ]
            along = [_dot(g, normal) for g in columns]
            M = [
                [_dot(gi, gj) - ai * aj for gj, aj in zip(columns, along, strict=True)]
                for gi, ai in zip(columns, along, strict=True)
            ]
            if len(columns) == 1:
                correction = b[0] * b[0] / M[0][0] if M[0][0] > 1e-12 else 0.0
            elif (
                len(columns) == 2
                and (det := M[0][0] * M[1][1] - M[0][1] ** 2) > 1e-9 * (M[0][0] + M[1][1]) ** 2
            ):  # the usual pair (a face against a vertex, two edges): invert directly
                correction = (
                    M[1][1] * b[0] * b[0] - 2.0 * M[0][1] * b[0] * b[1] + M[0][0] * b[1] * b[1]
                ) / det
            else:
                inverse = np.linalg.pinv(np.array(M), rcond=1e-9, hermitian=True)
                correction = float(np.array(b) @ inverse @ np.array(b))
            drift -= rho * correction
    jacobian.setflags(write=False)
    return PairDistance(
        name=name,
        distance=distance,
        point_on_body_in_world=read_only(p1),
        point_on_other_in_world=read_only(p2),
        normal_in_world=read_only(np.array(normal)),
        jacobian=jacobian[None, :],
        rate=rate,
        drift=drift,
    )


def free_axes(placed: Placed, core: Vector) -> list[Vector]:
    """World unit directions along which the core witness ``core`` slides freely: a capsule's
    axis if it is inside the segment; a box's axes along which it is not at a face; a hull's
    face or edge directions."""
    shape = placed.shape
    if isinstance(shape, Sphere):
        return []
    axes = placed.rotation.T.tolist()  # rows: the shape's axes in world axes
    relative = _sub(core, tuple(placed.origin.tolist()))
    if isinstance(shape, Capsule):
        axis = (axes[2][0], axes[2][1], axes[2][2])
        inside = abs(_dot(axis, relative)) < 0.5 * shape.length - FEATURE_TOLERANCE
        return [axis] if inside else []
    if isinstance(shape, ConvexHull):
        # rows of R are the world axes in the shape's frame: local = Rᵀ x, world = R local
        rows = placed.rotation.tolist()
        local = (_dot(axes[0], relative), _dot(axes[1], relative), _dot(axes[2], relative))
        return [
            (_dot(rows[0], g), _dot(rows[1], g), _dot(rows[2], g))  # type: ignore[arg-type]
            for g in shape.free_directions(local)
        ]
    return [
        (a[0], a[1], a[2])
        for a, size in zip(axes, shape.size, strict=True)
        if abs(_dot((a[0], a[1], a[2]), relative)) < 0.5 * size - FEATURE_TOLERANCE
    ]


def _normal(
    normal: list[float], p1: np.ndarray, p2: np.ndarray, first: Placed, second: Placed
) -> Vector:
    """coal's unit normal; where coal has none (cores that meet: two capsule axes crossing), the
    direction from the first witness to the second, else from the first body's origin to the
    second's, else world z: d is 0 or the cores overlap there, and any unit direction is a
    subgradient of it."""
    for candidate in (normal, (p2 - p1).tolist(), (second.origin - first.origin).tolist()):
        if math.sqrt(_dot(candidate, candidate)) > 1e-12:  # type: ignore[arg-type]
            return _unit(candidate)
    return (0.0, 0.0, 1.0)


def _unit(v: list[float]) -> Vector:
    norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / norm, v[1] / norm, v[2] / norm)


def _dot(a: Vector, b: Vector) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vector, b: Vector) -> Vector:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(a: Vector, b: Vector) -> Vector:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vector, b: Vector) -> Vector:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(k: float, a: Vector) -> Vector:
    return (k * a[0], k * a[1], k * a[2])
