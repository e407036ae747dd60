"""Collision shapes: coal geometry plus what the distance's drift needs of each (its *core* and
the directions along which a witness on it slides freely).

A shape is a core swept by a radius: a :class:`Sphere` is a point swept by its radius, a
:class:`Capsule` a segment along its local z, a :class:`Box` and a :class:`ConvexHull` are their
own cores (radius 0). Every length is in m, in the shape's own frame.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np

from taskstack.dynamics import read_only
from taskstack.errors import TaskError, ValueRangeError
from taskstack.validation import as_positive

#: Witness coordinates closer than this to a capsule end or a box face count as on it, m.
FEATURE_TOLERANCE = 1e-7
#: A hull's witness closer than this to a face's plane counts as on that face, m. coal's witnesses
#: are convex combinations of hull vertices, on their faces' planes to round-off (1e-16 m); the
#: planes of a mesh's nearly coplanar neighbour faces pass within 1e-6 m of them, so the
#: tolerance must stay far below that.
HULL_FEATURE_TOLERANCE = 1e-9

#: Faces of a hull whose normals are closer than this, rad, are one plane for the witness's
#: free directions.
COPLANAR_ANGLE = 1e-3


@dataclass(frozen=True)
class Sphere:
    """A sphere of ``radius`` m centred at its frame's origin."""

    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", as_positive("Sphere radius (m)", self.radius))

    @property
    def core_radius(self) -> float:
        """The radius that sweeps the core (a point), m."""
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
    def core_radius(self) -> float:
        """The radius that sweeps the core (the segment), m."""
        return self.radius

    def coal_geometry(self) -> coal.CollisionGeometry:
        """The coal shape."""
        return coal.Capsule(self.radius, self.length)


@dataclass(frozen=True)
class Box:
    """A box of side lengths ``size`` (3,) m along its local axes, centred at the origin (URDF's
    ``<box size>``; coal's ``Box(x, y, z)``)."""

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
    def core_radius(self) -> float:
        """0: a box is its own core."""
        return 0.0

    def coal_geometry(self) -> coal.CollisionGeometry:
        """The coal shape."""
        return coal.Box(*self.size)


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class ConvexHull:
    """The convex hull of ``points`` (k, 3), m, in the shape's frame (a mesh's vertices: the
    hull is computed here, by coal's qhull). coal computes its distances by GJK (EPA in
    penetration).

    Attributes:
        points: the points given (k, 3), m.
        vertices: the hull's vertices (v, 3), m.
        face_normals: unit outward normals of the hull's faces (f, 3).
        face_offsets: ``n·x + offset = 0`` on each face's plane (f,), m; ``≤ 0`` inside.

    A flat face has no curvature: where two bodies' flat faces (or a face and an edge) turn
    parallel the exact witness points jump across them and so does J_d (d itself stays
    continuous); pairs without a sphere are therefore smoothed by default, see
    :mod:`taskstack.collision.distance`.
    """

    points: np.ndarray
    vertices: np.ndarray = field(init=False, repr=False)
    face_normals: np.ndarray = field(init=False, repr=False)
    face_offsets: np.ndarray = field(init=False, repr=False)
    _geometry: coal.ConvexBase = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            points = np.array(self.points, dtype=float)
        except (TypeError, ValueError):
            points = np.zeros((0,))
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 4:
            raise ValueRangeError(
                f"ConvexHull points must be an array (k, 3) of k ≥ 4 points, m, got shape "
                f"{np.shape(points)}"
            )
        if not np.all(np.isfinite(points)):
            raise ValueRangeError("ConvexHull points must be finite")
        extent = float(np.ptp(points, axis=0).max())
        centred = points - points.mean(axis=0)
        if extent <= 0.0 or np.linalg.svd(centred, compute_uv=False)[-1] <= 1e-9 * extent:
            raise ValueRangeError(
                "ConvexHull points lie in a plane (or a line): the hull has no volume; "
                "use a Box for a thin plate"
            )
        stored = coal.StdVec_Vec3s()
        for p in points:
            stored.append(p)
        try:
            geometry = coal.ConvexBase.convexHull(stored, True, "Qt")  # faces kept: volume
        except Exception as exc:  # qhull's errors come as RuntimeError or ValueError
            raise TaskError(
                f"coal could not build the convex hull of {len(points)} points: {exc}"
            ) from None
        vertices = np.array(geometry.points(), dtype=float)
        normals = np.array(geometry.normals(), dtype=float)
        offsets = np.array(geometry.offsets(), dtype=float)
        object.__setattr__(self, "points", read_only(points))
        object.__setattr__(self, "vertices", read_only(vertices))
        object.__setattr__(self, "face_normals", read_only(normals))
        object.__setattr__(self, "face_offsets", read_only(offsets))
        object.__setattr__(self, "_geometry", geometry)

    @classmethod
    def from_file(
        cls, path: str | os.PathLike[str], scale: float | Sequence[float] = 1.0
    ) -> ConvexHull:
        """The hull of a mesh file's vertices (STL, OBJ, DAE, ...: what coal's loader, assimp,
        reads), scaled by ``scale`` (one factor or three), m. TaskError naming the file if it
        cannot be read."""
        factors = np.broadcast_to(np.array(scale, dtype=float), (3,)).copy()
        if not np.all(np.isfinite(factors)) or np.any(factors <= 0.0):
            raise ValueRangeError(f"mesh scale must be positive, got {scale!r}")
        try:
            mesh = coal.MeshLoader().load(str(Path(path).expanduser()), factors)
        except (ValueError, RuntimeError) as exc:
            first = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            raise TaskError(f"cannot read the mesh {path}: {first}") from None
        return cls(np.array(mesh.vertices(), dtype=float))

    @property
    def core_radius(self) -> float:
        """0: a hull is its own core."""
        return 0.0

    def coal_geometry(self) -> coal.CollisionGeometry:
        """The coal convex polytope (one object, shared: coal does not change it)."""
        return self._geometry


Shape = Sphere | Capsule | Box | ConvexHull
#: Every shape may be a robot body (J_d continuous: pairs without a sphere are smoothed).
RobotShape = Shape
