"""The narrow phase: what coal's signed distance of a pair gives, and its Jacobian J_d and drift
(computed for every pair at once in :mod:`taskstack.collision._kernel`, this is the derivation).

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
pseudo-inverse is used. Such a jump is a torque jump of the controller (measured on the Panda's
hulls: 20 N·m from one tick to the next, the same at 1 ms as at 2 ms). A pair with a sphere does
not have it (the distance from a point to a convex set is C¹); the others are smoothed.

**Smoothed pairs** (``CollisionModel(smoothing=ε)``, ε = 1 mm by default; pairs without a
sphere). Each core (vertices v_i: a capsule's two segment ends, a box's corners, a hull's
vertices; radius r) is replaced by the strictly convex body whose support function is, for unit u,
``h(u) = ε log Σ_i exp(uᵀv_i / ε) + r`` (extended positively homogeneously; world vertices).
It contains the shape and lies within ``ε ln k`` of it (k vertices), so the smoothed distance is
at most ``ε (ln k₁ + ln k₂)`` below the exact one, never above (measured on the Panda: up to
4 mm, two flat faces of many vertices). With σ = softmax(uᵀv/ε), the support point is
``s(u) = Σ σ_i v_i + (εH + r) u`` (H the entropy of σ) and the radius-of-curvature tensor
``K(u) = Cov_σ(v)/ε + (εH + r) I`` (on the plane ⊥ u), positive definite: the witnesses are
unique and move continuously, and so does J_d. The signed distance is
``d = max_{|n| = 1} φ(n)``, ``φ(n) = −h₁(n) − h₂(−n)``, found by Newton's method on the unit
sphere from coal's normal (gradient ``P (a₂ − a₁)`` with ``a₁ = s₁(n)``, ``a₂ = s₂(−n)``,
Hessian ``−(K₁ + K₂ + d P)``); then ``a₂ − a₁ = d n``. Envelope theorem: ``ḋ = nᵀ(v(a₂) − v(a₁))``
as above. Differentiating φ twice along the motion (each body's h turns with it) and the
optimality of n once::

    d̈ = nᵀ (γ(a₂) − γ(a₁)) − Σ_s (n × ω_s)ᵀ K_s (n × ω_s) + gᵀ (K₁ + K₂ + d P)⁻¹ g,
    g = P (v(a₂) − v(a₁) − K₂ (n × ω₂) − K₁ (n × ω₁))

(for two spheres, K = r I, it is the core formula above). ε trades the distance's bias against
how fast J_d turns where the exact one would jump: on the Panda's self_collision run the largest
torque step between 2 ms ticks is 19.6 N·m exact, 5.6 at ε = 1 mm, 3.2 at 3 mm, 1.3 at 10 mm,
and it halves with the control period (continuous), where the exact jump does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from taskstack.collision._kernel import BOX, CAPSULE, HULL, SPHERE
from taskstack.collision.shapes import (
    Box,
    Capsule,
    Shape,
    Sphere,
)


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


class ShapeTable:
    """What the compiled loop needs of a sequence of shapes, gathered once (arrays indexed like
    ``shapes``): ``kind`` (SPHERE, CAPSULE, BOX, HULL), ``size`` (k, 3) (a capsule's segment
    length, a box's sides), ``radius`` (the core's sweeping radius), and for hulls ``face_start``,
    ``face_count`` into the stacked ``face_normals`` (F, 3) and ``face_offsets`` (F,)."""

    def __init__(self, shapes: Sequence[Shape]) -> None:
        kinds, sizes, starts, counts = [], [], [], []
        normals, offsets, stacked = [np.zeros((1, 3))], [np.zeros(1)], 1  # row 0: numba indexes
        hulls: dict[int, int] = {}  # a shape shared by bodies: its faces once
        for shape in shapes:
            size, start, count = (0.0, 0.0, 0.0), 0, 0
            if isinstance(shape, Sphere):
                kind = SPHERE
            elif isinstance(shape, Capsule):
                kind, size = CAPSULE, (shape.length, 0.0, 0.0)
            elif isinstance(shape, Box):
                kind, size = BOX, shape.size
            else:
                kind, count = HULL, len(shape.face_offsets)
                if id(shape) not in hulls:
                    hulls[id(shape)] = stacked
                    normals.append(shape.face_normals)
                    offsets.append(shape.face_offsets)
                    stacked += count
                start = hulls[id(shape)]
            kinds.append(kind)
            sizes.append(size)
            starts.append(start)
            counts.append(count)
        self.kind = np.array(kinds, dtype=np.int64)
        self.size = np.array(sizes, dtype=float).reshape(-1, 3)
        self.radius = np.array([shape.core_radius for shape in shapes], dtype=float)
        self.face_start = np.array(starts, dtype=np.int64)
        self.face_count = np.array(counts, dtype=np.int64)
        self.face_normals = np.ascontiguousarray(np.vstack(normals))
        self.face_offsets = np.ascontiguousarray(np.concatenate(offsets))
        cores = [core_vertices(shape) for shape in shapes]
        counts_v = [len(c) for c in cores]
        self.vertex_start = np.cumsum([0, *counts_v[:-1]]).astype(np.int64)
        self.vertex_count = np.array(counts_v, dtype=np.int64)
        self.vertices = np.ascontiguousarray(np.vstack(cores))
        self.log_vertex_count = np.log(self.vertex_count.astype(float))


def core_vertices(shape: Shape) -> np.ndarray:
    """The vertices of a shape's core in its frame (k, 3), m: a sphere's centre, a capsule's two
    segment ends, a box's eight corners, a hull's vertices."""
    if isinstance(shape, Sphere):
        return np.zeros((1, 3))
    if isinstance(shape, Capsule):
        return np.array([[0.0, 0.0, -0.5 * shape.length], [0.0, 0.0, 0.5 * shape.length]])
    if isinstance(shape, Box):
        half = 0.5 * np.array(shape.size)
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        return signs * half
    return np.array(shape.vertices, dtype=float)


def unit_normals(
    normals: np.ndarray,
    p1: np.ndarray,
    p2: np.ndarray,
    origin1: np.ndarray,
    origin2: np.ndarray,
) -> np.ndarray:
    """coal's normals (k, 3) made unit; where coal has none (cores that meet: two capsule axes
    crossing), the direction from the first witness to the second, else from the first body's
    origin to the second's, else world z: d is 0 or the cores overlap there, and any unit
    direction is a subgradient of it."""
    out = np.array(normals, dtype=float)
    for candidate in (p2 - p1, origin2 - origin1):
        missing = np.linalg.norm(out, axis=1) <= 1e-12
        if not missing.any():
            break
        out[missing] = candidate[missing]
    missing = np.linalg.norm(out, axis=1) <= 1e-12
    out[missing] = (0.0, 0.0, 1.0)
    return out / np.linalg.norm(out, axis=1)[:, None]
