"""Collision geometry for the collision-avoidance task (spec §7): robot bodies, obstacles, and the
signed distance of each pair with its Jacobian and drift. No tasks here (see
:mod:`taskstack.tasks.collision`).

    model = CollisionModel(
        dynamics.model,
        bodies=[RobotBody("tool", "tool0", Sphere(0.05))],
        obstacles=[Obstacle("ball", Sphere(0.1), position_in_world=[0.5, 0.0, 0.4])],
    )
    for pair in model.evaluate(dynamics.compute(q, dq, model.frames())):
        pair.name, pair.distance, pair.jacobian    # "tool~ball", m, (1, n)

Shapes are coal primitives: :class:`Sphere`, :class:`Capsule` (a segment along its local z axis,
swept by a sphere) and :class:`Box`. Robot bodies are spheres or capsules, which keep the witness
points, and so J_d, continuous (spec §7: on a flat face they jump); boxes are obstacles only.
Every length is in m, every ``*_in_world`` array in world axes, rotations map the shape's axes
to the axes named after ``_in_``.

**Distance, Jacobian, drift.** coal returns the signed distance d (negative in penetration), the
witness points p1 (robot body) and p2 (obstacle or second body) and the unit normal n, with
``p2 = p1 + d n`` (n points from the first body to the second when they are apart). A sphere or a
capsule is a *core* (a point, a segment) swept by its radius r, a box its own core (r = 0); the
core witnesses ``a1 = p1 − r1 n``, ``a2 = p2 + r2 n`` are the closest core points, and
``ρ = d + r1 + r2 = nᵀ(a2 − a1)`` is the core distance. For a body point a attached to a frame
with origin o, the world-aligned point Jacobian is ``J(a) = J_lin − [a − o]× J_ang`` (the frame's
rows shifted), its velocity ``v(a) = J(a) q̇`` and its acceleration at q̈ = 0 (its drift)
``γ(a) = γ_lin + γ_ang × (a − o) + ω × (ω × (a − o))``, γ the frame's drift. A static obstacle's
points have J = 0, v = 0, γ = 0.

* ``ḋ = nᵀ (v(a2) − v(a1))``, so ``J_d = nᵀ (J(a2) − J(a1)) = nᵀ (J(p2) − J(p1))`` (the
  two agree since ``nᵀ [n]× = 0``), ``−nᵀ J(p1)`` for a static obstacle. The witnesses' sliding
  over the surfaces is tangent to them and does not change d at first order (envelope theorem).
* The drift is ``d̈`` at q̈ = 0. Locally ``ρ = min_u |r(t, u)|``, ``r = a2 − a1`` over the
  witnesses' free coordinates u (one along a capsule's axis when its core witness is inside the
  segment, none at an end cap or for a sphere; along a box's axes where the witness is not at a
  face: two on a face, one on an edge, none at a vertex), each moving the witness along a unit
  column g_j of G (3, k) with rate ``ġ_j = ω × g_j`` (0 on an obstacle). With ``ṙ = v(a2) − v(a1)``
  and ``r̈ = γ(a2) − γ(a1)`` at fixed u, ``P = I − n nᵀ``, differentiating the minimum twice
  (implicit function theorem, ``∂ρ/∂u = 0`` at the witnesses)::

      d̈ = nᵀ r̈ + ṙᵀ P ṙ / ρ − ρ bᵀ (Gᵀ P G)⁺ b,     b_j = ġ_jᵀ n + g_jᵀ ṙ / ρ

  The first term is the core witnesses' accelerations as body points; the second, the normal's
  rotation; the third takes back what the witnesses' sliding gives (zero when k = 0, e.g. two
  spheres; for a sphere against a box face it cancels the second: the distance to a plane is
  linear). The frame accelerations alone, ``nᵀ(γ(p2) − γ(p1))`` at the surface witnesses, are
  wrong by O(|ṙ|²/ρ) (measured > 1e-3 m/s² in ``tests/test_collision.py``). The formula holds in
  penetration too, a core inside a box included (ρ < 0), as long as the cores do not meet
  (ρ = 0: n is undefined there and the drift falls back to ``nᵀ r̈``).

d is smooth where the witnesses are unique and do not change feature; it is only C¹ where a
capsule's witness passes onto its end cap or a box witness onto an edge, and J_d jumps where the
witnesses jump (parallel capsules, a capsule parallel to a face, a core inside a box crossing
the box's medial plane), where Gᵀ P G is singular and its pseudo-inverse is used.

**Broad phase.** Each shape has a bounding sphere (a sphere itself; a capsule: radius + half its
length; a box: half its diagonal); ``|c1 − c2| − R1 − R2 ≤ d`` is a lower bound computed for all
pairs at once. A pair whose bound exceeds the margin gets no coal call (:class:`FarPair`). coal's
own broad-phase managers pay off for hundreds of objects, not the few bodies of an arm. Each pair
keeps its coal request and result and reuses the previous tick's GJK guess (spec §7) for the
pairs coal solves by GJK (capsule–box; sphere and capsule pairs and sphere–box have closed forms),
whose results may then differ from one call to the next within GJK_TOLERANCE.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from taskstack._checks import as_array, as_positive
from taskstack.dynamics import DynamicsState, FrameState, ModelInfo, read_only
from taskstack.errors import (
    CollisionGeometryWarning,
    TaskError,
    UnknownFrameError,
    ValueRangeError,
)
from taskstack.robots import RobotDescription

__all__ = [
    "Box",
    "Capsule",
    "CollisionModel",
    "FarPair",
    "Obstacle",
    "PairDistance",
    "RobotBody",
    "Sphere",
    "UrdfBodies",
    "bodies_from_urdf",
]

#: Witness coordinates closer than this to a capsule end or a box face count as on it, m.
FEATURE_TOLERANCE = 1e-7
#: GJK tolerance of coal's requests (pairs without a closed form: capsule–box), m.
GJK_TOLERANCE = 1e-10


# -- shapes ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` m centred at its frame's origin."""

    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", as_positive("Sphere radius (m)", self.radius))

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the origin holding the shape, m."""
        return self.radius

    def coal_geometry(self) -> coal.CollisionGeometry:
        """The coal shape."""
        return coal.Sphere(self.radius)


@dataclass(frozen=True)
class Capsule:
    """A segment of ``length`` m along the local z axis, centred at the origin, swept by a sphere
    of ``radius`` m: total extent ``length + 2 radius`` along z (coal's ``Capsule(radius, lz)``,
    whose ``halfLength`` is ``length / 2``)."""

    radius: float
    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", as_positive("Capsule radius (m)", self.radius))
        length = as_positive("Capsule length (m, between the cap centres)", self.length)
        object.__setattr__(self, "length", length)

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the origin holding the shape, m."""
        return self.radius + 0.5 * self.length

    def coal_geometry(self) -> coal.CollisionGeometry:
        """The coal shape."""
        return coal.Capsule(self.radius, self.length)


@dataclass(frozen=True)
class Box:
    """A box of side lengths ``size`` (3,) m along its local axes, centred at the origin (URDF's
    ``<box size>``; coal's ``Box(x, y, z)``). Obstacles only."""

    size: tuple[float, float, float]

    def __post_init__(self) -> None:
        try:
            values = tuple(float(s) for s in self.size)
        except (TypeError, ValueError):
            values = ()
        if len(values) != 3 or not all(math.isfinite(s) and s > 0.0 for s in values):
            raise ValueRangeError(
                f"Box size must be three finite side lengths > 0, m, got {self.size!r}"
            )
        object.__setattr__(self, "size", values)

    @property
    def bounding_radius(self) -> float:
        """Half the diagonal, m."""
        return 0.5 * math.sqrt(sum(s * s for s in self.size))

    def coal_geometry(self) -> coal.CollisionGeometry:
        """The coal shape."""
        return coal.Box(*self.size)


Shape = Sphere | Capsule | Box
RobotShape = Sphere | Capsule


def _radius(shape: Shape) -> float:
    """The sweeping radius of the shape's core (0 for a box, its own core)."""
    return 0.0 if isinstance(shape, Box) else shape.radius


def _check_name(kind: str, name: object) -> str:
    if not isinstance(name, str) or not name or any(c in name for c in "~:/"):
        raise TaskError(
            f"{kind} name must be a non-empty string without '~', ':' or '/' (they separate the "
            f"names of pairs and blocks), got {name!r}"
        )
    return name


def _rotation(label: str, value: object) -> np.ndarray:
    rotation = as_array(label, value, (3, 3))
    if abs(np.linalg.det(rotation) - 1.0) > 1e-6 or not np.allclose(
        rotation @ rotation.T, np.eye(3), atol=1e-6
    ):
        raise ValueRangeError(
            f"{label} must be a rotation matrix (orthonormal, det 1), got {value}"
        )
    return read_only(rotation)


# -- bodies and obstacles ---------------------------------------------------------------------
@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class RobotBody:
    """A collision body attached to a robot frame.

    Attributes:
        name: unique among bodies and obstacles (no '~', ':' or '/').
        frame: the frame it moves with (``ModelInfo.frame_names``).
        shape: a Sphere or a Capsule.
        position_in_frame: the shape's centre in the frame (3,), m.
        rotation_in_frame: the shape's axes in the frame's (3, 3) (a capsule lies along its z).
    """

    name: str
    frame: str
    shape: RobotShape
    position_in_frame: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation_in_frame: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        _check_name("collision body", self.name)
        if not isinstance(self.frame, str) or not self.frame:
            raise TaskError(f"body {self.name!r}: frame must be a frame name, got {self.frame!r}")
        if not isinstance(self.shape, Sphere | Capsule):
            raise TaskError(
                f"body {self.name!r}: a robot body is a Sphere or a Capsule (strictly convex, so "
                f"that J_d stays continuous), got {self.shape!r}; boxes may be obstacles"
            )
        position = as_array(f"body {self.name!r} position_in_frame", self.position_in_frame, (3,))
        object.__setattr__(self, "position_in_frame", read_only(position))
        label = f"body {self.name!r} rotation_in_frame"
        object.__setattr__(self, "rotation_in_frame", _rotation(label, self.rotation_in_frame))


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class Obstacle:
    """A static obstacle.

    Attributes:
        name: unique among bodies and obstacles (no '~', ':' or '/').
        shape: a Sphere, a Capsule or a Box.
        position_in_world: its centre (3,), m.
        rotation_in_world: its axes in world axes (3, 3).
    """

    name: str
    shape: Shape
    position_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation_in_world: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self) -> None:
        _check_name("obstacle", self.name)
        if not isinstance(self.shape, Sphere | Capsule | Box):
            raise TaskError(
                f"obstacle {self.name!r}: shape must be a Sphere, a Capsule or a Box, "
                f"got {self.shape!r}"
            )
        position = as_array(
            f"obstacle {self.name!r} position_in_world", self.position_in_world, (3,)
        )
        object.__setattr__(self, "position_in_world", read_only(position))
        label = f"obstacle {self.name!r} rotation_in_world"
        object.__setattr__(self, "rotation_in_world", _rotation(label, self.rotation_in_world))


# -- results ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class PairDistance:
    """A pair within the broad-phase margin, at one state (see the module docstring).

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


@dataclass(frozen=True)
class FarPair:
    """A pair beyond the broad-phase margin: not given to coal.

    Attributes:
        name: ``"<body>~<obstacle or body>"``.
        distance_lower_bound: the bounding spheres' gap ``|c1 − c2| − R1 − R2`` ≤ d, m.
    """

    name: str
    distance_lower_bound: float


@dataclass(frozen=True)
class _Pair:
    name: str
    first: int  # body index
    second: int  # body index (self pair) or obstacle index
    second_is_body: bool
    request: coal.DistanceRequest = field(compare=False)
    result: coal.DistanceResult = field(compare=False)


Vector = tuple[float, float, float]


class _Placed:
    """A body or obstacle at one state, as the narrow phase needs it (floats, world axes)."""

    __slots__ = ("centre", "frame", "geometry", "rotation", "shape", "transform")

    def __init__(
        self,
        shape: Shape,
        geometry: coal.CollisionGeometry,
        transform: coal.Transform3s,
        centre: np.ndarray,
        rotation: np.ndarray,
        frame: FrameState | None,
    ) -> None:
        self.shape, self.geometry, self.transform = shape, geometry, transform
        self.centre, self.rotation, self.frame = centre, rotation, frame


# -- the model --------------------------------------------------------------------------------
class CollisionModel:
    """Robot bodies, obstacles and self-collision pairs, bound to one robot model.

    Pairs: every body × every obstacle (in that order, named ``"<body>~<obstacle>"``), then the
    declared self pairs ``"<body>~<body>"``, both bodies moving.

    Args:
        model: the robot's ModelInfo; frame names are resolved here, once.
        bodies: robot collision bodies.
        obstacles: static obstacles.
        self_pairs: (body name, body name) pairs to keep apart.
    """

    def __init__(
        self,
        model: ModelInfo,
        bodies: Iterable[RobotBody],
        obstacles: Iterable[Obstacle] = (),
        self_pairs: Iterable[tuple[str, str]] = (),
    ) -> None:
        self.bodies = tuple(bodies)
        self.obstacles = tuple(obstacles)
        for body in self.bodies:
            if not isinstance(body, RobotBody):
                raise TaskError(f"bodies must be RobotBody records, got {body!r}")
        for obstacle in self.obstacles:
            if not isinstance(obstacle, Obstacle):
                raise TaskError(f"obstacles must be Obstacle records, got {obstacle!r}")
        names = [b.name for b in self.bodies] + [o.name for o in self.obstacles]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise TaskError(
                f"collision body and obstacle names must be unique; repeated: {repeated}"
            )
        if not self.bodies:
            raise TaskError("a CollisionModel needs at least one robot body")
        self.model = model
        self._frame_ids = tuple(self._resolve(model, body) for body in self.bodies)
        self._body_geometry = tuple(b.shape.coal_geometry() for b in self.bodies)
        self._obstacle_geometry = tuple(o.shape.coal_geometry() for o in self.obstacles)
        self._obstacle_transforms = tuple(
            coal.Transform3s(o.rotation_in_world, o.position_in_world) for o in self.obstacles
        )
        index = {b.name: i for i, b in enumerate(self.bodies)}
        pairs = [
            self._new_pair(f"{b.name}~{o.name}", i, j, False)
            for i, b in enumerate(self.bodies)
            for j, o in enumerate(self.obstacles)
        ]
        seen: set[frozenset[str]] = set()
        for pair in self_pairs:
            if isinstance(pair, str) or len(tuple(pair)) != 2:
                raise TaskError(f"a self pair is two body names, got {pair!r}")
            first, second = tuple(pair)
            for name in (first, second):
                if name not in index:
                    raise TaskError(
                        f"self pair {pair!r}: unknown body {name!r}; bodies: {', '.join(index)}"
                    )
            if first == second or frozenset(pair) in seen:
                problem = "a body with itself" if first == second else "declared twice"
                raise TaskError(f"self pair {pair!r} is {problem}")
            if self._frame_ids[index[first]] == self._frame_ids[index[second]]:
                raise TaskError(
                    f"self pair {pair!r}: both bodies are on frame {self.bodies[index[first]].frame!r}"
                    ", their distance never changes"
                )
            seen.add(frozenset(pair))
            pairs.append(self._new_pair(f"{first}~{second}", index[first], index[second], True))
        self._pairs = tuple(pairs)
        nb = len(self.bodies)
        self._first = np.array([p.first for p in pairs], dtype=int)
        self._second_stacked = np.array(
            [p.second if p.second_is_body else nb + p.second for p in pairs], dtype=int
        )
        self._bounds = np.array([s.shape.bounding_radius for s in (*self.bodies, *self.obstacles)])
        self._obstacle_centres = np.array(
            [o.position_in_world for o in self.obstacles], dtype=float
        ).reshape(-1, 3)
        # None: the body sits at its frame's origin with the frame's axes (no per-tick products)
        self._in_frame = [
            None
            if not b.position_in_frame.any() and np.array_equal(b.rotation_in_frame, np.eye(3))
            else b.position_in_frame
            for b in self.bodies
        ]
        self._placed_obstacles = [
            _Placed(o.shape, geometry, transform, o.position_in_world, o.rotation_in_world, None)
            for o, geometry, transform in zip(
                self.obstacles, self._obstacle_geometry, self._obstacle_transforms, strict=True
            )
        ]

    @staticmethod
    def _resolve(model: ModelInfo, body: RobotBody) -> int:
        try:
            return model.frame_id(body.frame)
        except UnknownFrameError as exc:
            raise UnknownFrameError(
                "frame", body.frame, model.frame_names, hint=f"collision body {body.name!r}"
            ) from exc

    @staticmethod
    def _new_pair(name: str, first: int, second: int, second_is_body: bool) -> _Pair:
        request = coal.DistanceRequest()
        request.enable_signed_distance = True
        request.gjk_tolerance = GJK_TOLERANCE
        request.gjk_initial_guess = coal.GJKInitialGuess.CachedGuess
        return _Pair(name, first, second, second_is_body, request, coal.DistanceResult())

    @property
    def pair_names(self) -> tuple[str, ...]:
        """Every pair's name, in evaluation order."""
        return tuple(p.name for p in self._pairs)

    def frames(self) -> tuple[int, ...]:
        """Frame ids the bodies move with (ask the dynamics backend for them)."""
        return tuple(sorted(set(self._frame_ids)))

    # -- evaluation -------------------------------------------------------------------------------
    def evaluate(
        self, state: DynamicsState, margin: float = math.inf
    ) -> list[PairDistance | FarPair]:
        """Every pair at ``state``, in ``pair_names`` order: a PairDistance where the bounding
        spheres' gap is at most ``margin`` m, else a FarPair (no coal call)."""
        frames = [state.frame(i) for i in self._frame_ids]
        centres = [
            f.position_in_world
            if offset is None
            else f.position_in_world + f.rotation_in_world @ offset
            for f, offset in zip(frames, self._in_frame, strict=True)
        ]
        bounds = self._lower_bounds(centres)
        placed: dict[int, _Placed] = {}
        out: list[PairDistance | FarPair] = []
        for pair, bound in zip(self._pairs, bounds.tolist(), strict=True):
            if bound > margin:
                out.append(FarPair(pair.name, bound))
                continue
            first = self._place_body(pair.first, frames, centres, placed)
            second = (
                self._place_body(pair.second, frames, centres, placed)
                if pair.second_is_body
                else self._placed_obstacles[pair.second]
            )
            out.append(self._narrow(pair, first, second))
        return out

    def _place_body(
        self, i: int, frames: list[FrameState], centres: list[np.ndarray], cache: dict[int, _Placed]
    ) -> _Placed:
        if i not in cache:
            body, frame = self.bodies[i], frames[i]
            rotation = frame.rotation_in_world
            if self._in_frame[i] is not None:
                rotation = rotation @ body.rotation_in_frame
            transform = coal.Transform3s(rotation, centres[i])
            geometry = self._body_geometry[i]
            cache[i] = _Placed(body.shape, geometry, transform, centres[i], rotation, frame)
        return cache[i]

    def _lower_bounds(self, body_centres: list[np.ndarray]) -> np.ndarray:
        """``|c1 − c2| − R1 − R2`` for every pair (pairs,), m: bodies and obstacles stacked."""
        centres = np.vstack([np.array(body_centres).reshape(-1, 3), self._obstacle_centres])
        gap = np.linalg.norm(centres[self._first] - centres[self._second_stacked], axis=1)
        return gap - self._bounds[self._first] - self._bounds[self._second_stacked]

    def _narrow(self, pair: _Pair, first: _Placed, second: _Placed) -> PairDistance:
        """coal's distance and witnesses, then J_d and the drift (module docstring). The 3-vector
        algebra runs on Python floats: numpy's per-call cost dominates at this size."""
        result = pair.result
        result.clear()  # coal only overwrites a result with a smaller distance
        distance = float(
            coal.distance(
                first.geometry, first.transform, second.geometry, second.transform,
                pair.request, result,
            )
        )  # fmt: skip
        pair.request.updateGuess(result)  # warm start the next tick's GJK (spec §7)
        p1, p2 = result.getNearestPoint1(), result.getNearestPoint2()
        normal = _unit(result.normal.tolist())
        r1, r2 = _radius(first.shape), _radius(second.shape)
        rho = distance + r1 + r2  # core distance, = nᵀ(a2 − a1)

        jacobian = np.zeros(self.model.nv)
        velocity = (0.0, 0.0, 0.0)  # ṙ = v(a2) − v(a1)
        acceleration = (0.0, 0.0, 0.0)  # r̈ = γ(a2) − γ(a1)
        columns: list[Vector] = []  # g_j
        rates: list[Vector] = []  # ġ_j
        for placed, point, radius, sign in ((first, p1, -r1, -1.0), (second, p2, r2, 1.0)):
            core = _add(
                tuple(point.tolist()), _scale(radius, normal)
            )  # a1 = p1 − r1 n, a2 = p2 + r2 n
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
            for axis in _free_axes(placed, core):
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
                else:
                    inverse = np.linalg.pinv(np.array(M), rcond=1e-9, hermitian=True)
                    correction = float(np.array(b) @ inverse @ np.array(b))
                drift -= rho * correction
        jacobian.setflags(write=False)
        return PairDistance(
            name=pair.name,
            distance=distance,
            point_on_body_in_world=read_only(p1),
            point_on_other_in_world=read_only(p2),
            normal_in_world=read_only(np.array(normal)),
            jacobian=jacobian[None, :],
            rate=rate,
            drift=drift,
        )


def _free_axes(placed: _Placed, core: Vector) -> list[Vector]:
    """World unit directions along which the core witness ``core`` slides freely: a capsule's
    axis if it is inside the segment, a box's axes along which it is not at a face."""
    shape = placed.shape
    if isinstance(shape, Sphere):
        return []
    axes = placed.rotation.T.tolist()  # rows: the shape's axes in world axes
    relative = _sub(core, tuple(placed.centre.tolist()))
    if isinstance(shape, Capsule):
        axis = (axes[2][0], axes[2][1], axes[2][2])
        inside = abs(_dot(axis, relative)) < 0.5 * shape.length - FEATURE_TOLERANCE
        return [axis] if inside else []
    return [
        (a[0], a[1], a[2])
        for a, size in zip(axes, shape.size, strict=True)
        if abs(_dot((a[0], a[1], a[2]), relative)) < 0.5 * size - FEATURE_TOLERANCE
    ]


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


# -- bodies from a URDF -----------------------------------------------------------------------
@dataclass(frozen=True)
class UrdfBodies:
    """Collision bodies read from a URDF's ``<collision>`` elements.

    Attributes:
        bodies: one RobotBody per primitive, named after its link (``"<link>.<i>"`` when a link
            has several), attached to the link's frame.
        skipped: one line per ``<collision>`` not converted (meshes), saying which and why.
    """

    bodies: tuple[RobotBody, ...]
    skipped: tuple[str, ...]


def bodies_from_urdf(
    robot: RobotDescription | str | Path, links: Sequence[str] | None = None
) -> UrdfBodies:
    """Robot bodies from the URDF collision geometry, each enclosing its primitive:

    * ``<sphere>``: the sphere;
    * ``<cylinder radius length>``: the capsule of that radius and segment length (it holds the
      cylinder, caps overhanging by the radius);
    * ``<box size>``: the capsule along the box's longest side, segment that side, radius the
      half-diagonal of the other two (conservative: spec §7 asks for strictly convex bodies);
    * ``<mesh>``: skipped, listed in ``skipped`` and named in a CollisionGeometryWarning (declare
      spheres or capsules for them).

    Args:
        robot: a RobotDescription, or the URDF file.
        links: read only these links (default every link).

    Reads the ``<collision>`` elements with ``xml.etree`` (``taskstack.urdf`` reads the kinematic
    tree, not collision geometry). Frames are the link frames, as Pinocchio names them.
    """
    path = Path(robot.urdf_path if isinstance(robot, RobotDescription) else robot)
    try:
        root = ET.fromstring(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ET.ParseError) as exc:
        raise TaskError(f"cannot read the collision geometry of the URDF {path}: {exc}") from None
    elements = {link.get("name", ""): link for link in root.findall("link")}
    if links is not None:
        unknown = [name for name in links if name not in elements]
        if unknown:
            raise TaskError(f"{path}: no links {unknown}; links: {', '.join(elements)}")
        elements = {name: elements[name] for name in links}
    bodies: list[RobotBody] = []
    skipped: list[str] = []
    for link, element in elements.items():
        collisions = element.findall("collision")
        for i, collision in enumerate(collisions):
            name = link if len(collisions) == 1 else f"{link}.{i}"
            where = f"{path}: link {link!r} <collision> {i}"
            position, rotation = _origin(collision.find("origin"), where)
            geometry = collision.find("geometry")
            shape_element = None if geometry is None else next(iter(geometry), None)
            if shape_element is None:
                raise TaskError(f"{where} has no <geometry>")
            tag = shape_element.tag
            if tag == "sphere":
                shape: RobotShape = Sphere(_attr(shape_element, "radius", where))
            elif tag == "cylinder":
                radius = _attr(shape_element, "radius", where)
                shape = Capsule(radius, _attr(shape_element, "length", where))
            elif tag == "box":
                size = np.array(_floats(shape_element.get("size", ""), 3, f"{where} <box size>"))
                longest = int(np.argmax(size))
                others = np.delete(size, longest)
                shape = Capsule(0.5 * float(np.linalg.norm(others)), float(size[longest]))
                to_axis = np.roll(np.eye(3), 2 - longest, axis=1)  # local z → the longest side
                rotation = rotation @ to_axis
            else:
                skipped.append(f"{link} <collision> {i}: <{tag}> is not a primitive, skipped")
                continue
            bodies.append(RobotBody(name, link, shape, position, rotation))
    if skipped:
        warnings.warn(
            f"{path.name}: {len(skipped)} collision element(s) did not become bodies (only "
            "spheres, cylinders and boxes do; declare RobotBody spheres or capsules for the "
            f"others): {'; '.join(skipped)}",
            CollisionGeometryWarning,
            stacklevel=2,
        )
    return UrdfBodies(tuple(bodies), tuple(skipped))


def _origin(element: ET.Element | None, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Position (3,) and rotation (3, 3) of a URDF ``<origin xyz rpy>`` (R = Rz(y) Ry(p) Rx(r))."""
    if element is None:
        return np.zeros(3), np.eye(3)
    xyz = np.array(_floats(element.get("xyz", "0 0 0"), 3, f"{where} <origin xyz>"))
    roll, pitch, yaw = _floats(element.get("rpy", "0 0 0"), 3, f"{where} <origin rpy>")
    return xyz, np.array(pin.rpy.rpyToMatrix(roll, pitch, yaw))


def _floats(text: str, count: int, where: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise TaskError(f"{where} = {text!r}: expected {count} finite numbers")
    return values


def _attr(element: ET.Element, key: str, where: str) -> float:
    return _floats(element.get(key, ""), 1, f"{where} <{element.tag} {key}>")[0]
