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
from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np

from taskstack.collision._kernel import BOX, CAPSULE, HULL, SPHERE, pair_derivatives
from taskstack.collision.shapes import (
    COPLANAR_ANGLE,
    FEATURE_TOLERANCE,
    HULL_FEATURE_TOLERANCE,
    Box,
    Capsule,
    Shape,
    Sphere,
    Vector,
)
from taskstack.dynamics import FrameState, read_only

__all__ = ["PairDistance", "Placed", "ShapeTable", "pair_distances"]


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


class ShapeTable:
    """What the compiled loop needs of each shape of a collision model, gathered once: its kind
    and sizes, and every hull's faces stacked."""

    def __init__(self, shapes: Sequence[Shape]) -> None:
        self._rows: dict[int, tuple[int, tuple[float, float, float], int, int]] = {}
        normals, offsets, start = [np.zeros((0, 3))], [np.zeros(0)], 0
        for shape in shapes:
            if id(shape) in self._rows:
                continue
            if isinstance(shape, Sphere):
                row = (SPHERE, (0.0, 0.0, 0.0), 0, 0)
            elif isinstance(shape, Capsule):
                row = (CAPSULE, (shape.length, 0.0, 0.0), 0, 0)
            elif isinstance(shape, Box):
                row = (BOX, shape.size, 0, 0)
            else:
                faces = len(shape.face_offsets)
                row = (HULL, (0.0, 0.0, 0.0), start, faces)
                normals.append(shape.face_normals)
                offsets.append(shape.face_offsets)
                start += faces
            self._rows[id(shape)] = row
        self.face_normals = np.ascontiguousarray(np.vstack(normals))
        self.face_offsets = np.ascontiguousarray(np.concatenate(offsets))
        if start == 0:  # numba wants arrays it can index
            self.face_normals, self.face_offsets = np.zeros((1, 3)), np.zeros(1)

    def row(self, shape: Shape) -> tuple[int, tuple[float, float, float], int, int]:
        """(kind, sizes, first face, faces) of ``shape``."""
        return self._rows[id(shape)]


def pair_distances(
    contacts: Sequence[tuple[str, Placed, Placed, float, coal.DistanceResult]],
    nv: int,
    table: ShapeTable,
) -> list[PairDistance]:
    """J_d (1, nv), ḋ and the drift of each pair coal measured (module docstring): ``contacts``
    holds, per pair, its name, its two bodies as placed, coal's distance and coal's result (its
    witnesses and normal); ``table`` the shapes' data. The algebra of every pair, the witnesses'
    free directions included, runs in one compiled call (:mod:`taskstack.collision._kernel`)."""
    if not contacts:
        return []
    normals, cores1, cores2, rhos, witnesses = [], [], [], [], []
    slots_of, rows, origins_of, rotations_of = [], [], [], []
    slots: dict[int, int] = {id(None): 0}  # slot 0: a frame at rest (obstacles)
    frames: list[FrameState | None] = [None]
    for _, first, second, distance, result in contacts:
        p1, p2 = result.getNearestPoint1(), result.getNearestPoint2()
        n = _normal(result.normal.tolist(), p1, p2, first, second)
        r1, r2 = first.shape.core_radius, second.shape.core_radius
        w1, w2 = p1.tolist(), p2.tolist()
        cores1.append((w1[0] - r1 * n[0], w1[1] - r1 * n[1], w1[2] - r1 * n[2]))  # a1 = p1 − r1 n
        cores2.append((w2[0] + r2 * n[0], w2[1] + r2 * n[1], w2[2] + r2 * n[2]))  # a2 = p2 + r2 n
        normals.append(n)
        rhos.append(distance + r1 + r2)  # core distance, = nᵀ(a2 − a1)
        witnesses.append((p1, p2, n))
        pair_slots = []
        for placed in (first, second):
            key = id(placed.frame)
            if key not in slots:
                slots[key] = len(frames)
                frames.append(placed.frame)
            pair_slots.append(slots[key])
            rows.append(table.row(placed.shape))
            origins_of.append(placed.origin)
            rotations_of.append(placed.rotation)
        slots_of.append(pair_slots)
    k = len(contacts)
    kinds, sizes, starts, counts = zip(*rows, strict=True)
    shape = (k, 2)
    kind = np.array(kinds, dtype=np.int64).reshape(shape)
    shape_size = np.array(sizes, dtype=float).reshape(k, 2, 3)
    face_start = np.array(starts, dtype=np.int64).reshape(shape)
    face_count = np.array(counts, dtype=np.int64).reshape(shape)
    shape_origin = np.array(origins_of).reshape(k, 2, 3)
    shape_rotation = np.array(rotations_of).reshape(k, 2, 3, 3)
    slot = np.array(slots_of, dtype=np.int64)
    normal, a1, a2 = np.array(normals), np.array(cores1), np.array(cores2)
    rho = np.array(rhos)
    origins = np.zeros((len(frames), 3))
    twists, drifts = np.zeros((len(frames), 6)), np.zeros((len(frames), 6))
    jacobians = np.zeros((len(frames), 6, nv))
    for f, frame in enumerate(frames[1:], start=1):
        origins[f] = frame.position_in_world
        twists[f] = frame.velocity_in_world
        drifts[f] = frame.drift_in_world
        jacobians[f] = frame.jacobian_in_world
    jacobian, rate, drift = pair_derivatives(
        normal, a1, a2, rho, slot, kind, shape_origin, shape_rotation, shape_size, face_start,
        face_count, table.face_normals, table.face_offsets, origins, twists, drifts, jacobians,
        FEATURE_TOLERANCE, HULL_FEATURE_TOLERANCE, COPLANAR_ANGLE,
    )  # fmt: skip
    jacobian.setflags(write=False)
    rates, drift_values = rate.tolist(), drift.tolist()
    return [
        PairDistance(
            name=name,
            distance=distance,
            point_on_body_in_world=read_only(p1),
            point_on_other_in_world=read_only(p2),
            normal_in_world=read_only(np.array(n)),
            jacobian=jacobian[i : i + 1],
            rate=rates[i],
            drift=drift_values[i],
        )
        for i, ((name, _, _, distance, _), (p1, p2, n)) in enumerate(
            zip(contacts, witnesses, strict=True)
        )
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
